# The settings of the API and the workers (store/config.py, and the API's own in service/settings.py:
# each an environment variable of the same name). Change the Redis URLs if the Redis are elsewhere;
# every other setting has a default.
apiVersion: v1
kind: ConfigMap
metadata:
  name: shapespectra
  labels: {app.kubernetes.io/name: shapespectra}
data:
  REDIS_URL: redis://shapespectra-redis-queue:6379/0
  CACHE_REDIS_URL: redis://shapespectra-redis-cache:6379/0
  KEY_PREFIX: "shapespectra:"
  QUEUE_NAME: shapespectra      # keda.yaml's listName is rq:queue:<QUEUE_NAME>: change both together
  MAX_RESULT_BYTES: "268435456"  # a quarter of the cache Redis's maxmemory (redis.yaml)
  REFILTER_CACHE_BYTES: "536870912"
  MAX_UPLOAD_BYTES: "209715200"
  INTAKE_PROCESSES: "2"
  MAX_JOB_MEMORY_BYTES: "3221225472"  # under the worker container's memory limit (workers.yaml)
---
# The API keys accepted as `Authorization: Bearer <key>` (a JSON list; empty list: open) and the
# password of both Redis servers (redis.yaml's --requirepass; the API and the workers send it to the
# URLs above, which carry none). Replace both before applying, e.g.
#   kubectl create secret generic shapespectra --from-literal=API_KEYS='["..."]' \
#     --from-literal=REDIS_PASSWORD="$(openssl rand -hex 24)"
apiVersion: v1
kind: Secret
metadata:
  name: shapespectra
  labels: {app.kubernetes.io/name: shapespectra}
type: Opaque
stringData:
  API_KEYS: '["change-me"]'
  REDIS_PASSWORD: change-me-too
