# Deployment: the queue's Redis, the cache's Redis, the API and the workers.
#   bash dev.sh deploy                 builds the images, generates the Redis password, starts it all
#   REDIS_PASSWORD=... docker compose up -d --scale worker=4
# Two Redis servers, so that a cache that evicts never evicts the queue's bookkeeping: the queue's
# never evicts (noeviction), the cache's keeps within maxmemory by forgetting the least recently
# used meshes and bands (allkeys-lru). One uvicorn process per API container, so /metrics counts
# everything the container answered; run more API containers behind a load balancer to scale it.
# Both Redis servers require REDIS_PASSWORD (URL-safe characters: it goes into the URLs). Redis
# reads it from a config file it writes at start, so that it is not on any command line.
# deploy/compose.tls.yml on top: TLS between every container and Redis (rediss://).
# Environment: REDIS_PASSWORD (required), IMAGE (default shapespectra:latest), REDIS_IMAGE (default
# redis:7; dev.sh deploy builds Debian's redis-server where no registry answers), API_PORT (8000,
# published on 127.0.0.1 only), REDIS_SCHEME (redis, or rediss with compose.tls.yml).
x-app: &app
  image: ${IMAGE:-shapespectra:latest}
  build: .
  restart: unless-stopped
  environment:
    REDIS_URL: ${REDIS_SCHEME:-redis}://:${REDIS_PASSWORD:?set REDIS_PASSWORD (bash dev.sh deploy makes one)}@redis-queue:6379/0
    CACHE_REDIS_URL: ${REDIS_SCHEME:-redis}://:${REDIS_PASSWORD:?set REDIS_PASSWORD}@redis-cache:6379/0
    MAX_RESULT_BYTES: "1073741824"   # a quarter of the cache's maxmemory
  depends_on:
    redis-queue:
      condition: service_healthy
    redis-cache:
      condition: service_healthy

x-redis: &redis
  image: ${REDIS_IMAGE:-redis:7}
  restart: unless-stopped
  environment:
    REDIS_PASSWORD: ${REDIS_PASSWORD:?set REDIS_PASSWORD}
    REDISCLI_AUTH: ${REDIS_PASSWORD:?set REDIS_PASSWORD}
  healthcheck:
    test: ["CMD", "redis-cli", "ping"]
    interval: 5s

services:
  redis-queue:
    <<: *redis
    command:
      - sh
      - -c
      - umask 077; printf 'requirepass "%s"\n' "$$REDIS_PASSWORD" > /tmp/redis.conf;
        exec redis-server /tmp/redis.conf "$$@" $$REDIS_TLS_ARGS
      - redis-server
      - --appendonly
      - "yes"
      - --maxmemory-policy
      - noeviction
    volumes:
      - queue-data:/data

  redis-cache:
    <<: *redis
    command:
      - sh
      - -c
      - umask 077; printf 'requirepass "%s"\n' "$$REDIS_PASSWORD" > /tmp/redis.conf;
        exec redis-server /tmp/redis.conf "$$@" $$REDIS_TLS_ARGS
      - redis-server
      - --appendonly
      - "yes"
      - --maxmemory
      - 4gb
      - --maxmemory-policy
      - allkeys-lru
    volumes:
      - cache-data:/data

  api:
    <<: *app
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
      - "127.0.0.1:${API_PORT:-8000}:8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=3)"]
      interval: 10s

  worker:
    <<: *app
    command: ["python", "-m", "worker"]
    healthcheck:
      test: ["CMD", "python", "-m", "worker", "--check"]
      interval: 30s

volumes:
  queue-data:
  cache-data:
