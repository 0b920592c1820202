# The rq workers (`python -m worker`), each one decomposition at a time. No HTTP server: liveness is
# an exec probe, `python -m worker --check` (Redis answers and a worker of this pod listens on the
# queue); no readiness probe, as no Service sends them traffic. keda.yaml scales the replicas on the
# queue's length (to zero when idle); without KEDA, set replicas here.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: shapespectra-worker
  labels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: worker}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: worker}
  template:
    metadata:
      labels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: worker}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001}
      # on a scale-down, SIGTERM is rq's warm shutdown: the running job finishes first; give it the
      # longest a job may take (MAX_JOB_SECONDS). A worker killed anyway has its job retried.
      terminationGracePeriodSeconds: 1800
      containers:
        - name: worker
          image: shapespectra:latest
          imagePullPolicy: IfNotPresent
          command: ["python", "-m", "worker"]
          envFrom:
            - configMapRef: {name: shapespectra}
            - secretRef: {name: shapespectra}  # REDIS_PASSWORD
          livenessProbe:
            exec: {command: ["python", "-m", "worker", "--check"]}
            initialDelaySeconds: 30
            periodSeconds: 30
            timeoutSeconds: 15
            failureThreshold: 3
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {cpu: "2", memory: 4Gi}
          securityContext: {allowPrivilegeEscalation: false, capabilities: {drop: ["ALL"]}}
