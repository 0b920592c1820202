# The HTTP API: one uvicorn process per pod (so /metrics counts everything the pod answered); scale
# with replicas. Ready (/readyz) once Redis answers; alive (/healthz) while the process serves.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: shapespectra-api
  labels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: api}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: api}
  template:
    metadata:
      labels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: api}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001}
      containers:
        - name: api
          image: shapespectra:latest   # push the image to your registry and name it here
          imagePullPolicy: IfNotPresent
          command:
            - uvicorn
            - service.asgi:app
            - --host
            - 0.0.0.0
            - --port
            - "8000"
            - --http
            - service.protocol:HttpProtocol
            - --timeout-keep-alive
            - "5"
            - --limit-concurrency
            - "1000"
          ports:
            - {name: http, containerPort: 8000}
          envFrom:
            - configMapRef: {name: shapespectra}
            - secretRef: {name: shapespectra}
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
            timeoutSeconds: 3
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            initialDelaySeconds: 10
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          resources:
            requests: {cpu: 500m, memory: 1Gi}
            limits: {cpu: "2", memory: 2Gi}
          securityContext: {allowPrivilegeEscalation: false, capabilities: {drop: ["ALL"]}}
---
apiVersion: v1
kind: Service
metadata:
  name: shapespectra-api
  labels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: api}
spec:
  selector: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: api}
  ports:
    - {name: http, port: 80, targetPort: http}
