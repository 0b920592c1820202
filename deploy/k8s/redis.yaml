# Two Redis, as in docker-compose.yml: the queue's never evicts (noeviction) and keeps an append-only
# file, so no job or finished decomposition is lost on a restart; the cache's keeps within maxmemory
# by forgetting the least recently used meshes and bands (allkeys-lru). Each on a persistent volume.
apiVersion: v1
kind: Service
metadata:
  name: shapespectra-redis-queue
  labels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: redis-queue}
spec:
  clusterIP: None
  selector: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: redis-queue}
  ports:
    - {name: redis, port: 6379, targetPort: redis}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: shapespectra-redis-queue
  labels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: redis-queue}
spec:
  serviceName: shapespectra-redis-queue
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: redis-queue}
  template:
    metadata:
      labels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: redis-queue}
    spec:
      containers:
        - name: redis
          image: redis:7
          args: ["redis-server", "--appendonly", "yes", "--maxmemory-policy", "noeviction", "--dir", "/data",
                 "--requirepass", "$(REDISCLI_AUTH)"]
          env:
            - name: REDISCLI_AUTH  # the password: --requirepass below, and redis-cli's probes read it
              valueFrom: {secretKeyRef: {name: shapespectra, key: REDIS_PASSWORD}}
          ports:
            - {name: redis, containerPort: 6379}
          readinessProbe:
            exec: {command: ["redis-cli", "ping"]}
            periodSeconds: 5
          livenessProbe:
            exec: {command: ["redis-cli", "ping"]}
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests: {cpu: 100m, memory: 256Mi}
            limits: {memory: 1Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests: {storage: 5Gi}
---
apiVersion: v1
kind: Service
metadata:
  name: shapespectra-redis-cache
  labels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: redis-cache}
spec:
  clusterIP: None
  selector: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: redis-cache}
  ports:
    - {name: redis, port: 6379, targetPort: redis}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: shapespectra-redis-cache
  labels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: redis-cache}
spec:
  serviceName: shapespectra-redis-cache
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: redis-cache}
  template:
    metadata:
      labels: {app.kubernetes.io/name: shapespectra, app.kubernetes.io/component: redis-cache}
    spec:
      containers:
        - name: redis
          image: redis:7
          # maxmemory under the container's memory limit (Redis needs headroom for its own buffers)
          args: ["redis-server", "--appendonly", "yes", "--maxmemory", "1gb", "--maxmemory-policy", "allkeys-lru", "--dir", "/data",
                 "--requirepass", "$(REDISCLI_AUTH)"]
          env:
            - name: REDISCLI_AUTH  # the password: --requirepass below, and redis-cli's probes read it
              valueFrom: {secretKeyRef: {name: shapespectra, key: REDIS_PASSWORD}}
          ports:
            - {name: redis, containerPort: 6379}
          readinessProbe:
            exec: {command: ["redis-cli", "ping"]}
            periodSeconds: 5
          livenessProbe:
            exec: {command: ["redis-cli", "ping"]}
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests: {cpu: 100m, memory: 1280Mi}
            limits: {memory: 1536Mi}
          volumeMounts:
            - {name: data, mountPath: /data}
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests: {storage: 5Gi}
