# Needs KEDA (keda.sh) in the cluster. Scales the workers on the length of the rq queue's list in the
# queue's Redis, `rq:queue:<QUEUE_NAME>` (configmap.yaml): one worker per listLength queued jobs,
# up to maxReplicaCount, and to zero once the queue has been empty for cooldownPeriod seconds.
apiVersion: keda.sh/v1alpha1
kind: ScaledObject
metadata:
  name: shapespectra-worker
  labels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: worker}
spec:
  scaleTargetRef:
    name: shapespectra-worker
  minReplicaCount: 0
  maxReplicaCount: 8
  pollingInterval: 10
  cooldownPeriod: 300
  triggers:
    - type: redis
      metadata:
        address: shapespectra-redis-queue:6379
        listName: rq:queue:shapespectra
        listLength: "1"
        databaseIndex: "0"
      authenticationRef:
        name: shapespectra-redis
---
# The queue Redis's password for the scaler, from the Secret the API and the workers read.
apiVersion: keda.sh/v1alpha1
kind: TriggerAuthentication
metadata:
  name: shapespectra-redis
  labels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: worker}
spec:
  secretTargetRef:
    - parameter: password
      name: shapespectra
      key: REDIS_PASSWORD
