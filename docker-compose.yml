# Deployment: the queue's Redis, the cache's Redis, the API and the workers. Scale workers with
#   docker compose up --scale worker=4
# Two Redis servers, so that a cache that evicts never evicts the queue's bookkeeping: the queue's
# never evicts (noeviction), the cache's keeps within maxmemory by forgetting the least recently
# used meshes and bands (allkeys-lru). One uvicorn process per API container, so /metrics counts
# everything the container answered; run more API containers behind a load balancer to scale it.
x-app: &app
  image: shapespectra:latest
  build: .
  restart: unless-stopped
  environment:
    REDIS_URL: redis://redis-queue:6379/0
    CACHE_REDIS_URL: redis://redis-cache:6379/0
    MAX_RESULT_BYTES: "1073741824"   # a quarter of the cache's maxmemory
  depends_on:
    redis-queue:
      condition: service_healthy
    redis-cache:
      condition: service_healthy

services:
  redis-queue:
    image: redis:7
    restart: unless-stopped
    command: ["redis-server", "--appendonly", "yes", "--maxmemory-policy", "noeviction"]
    volumes:
      - queue-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s

  redis-cache:
    image: redis:7
    restart: unless-stopped
    command: ["redis-server", "--appendonly", "yes", "--maxmemory", "4gb", "--maxmemory-policy", "allkeys-lru"]
    volumes:
      - cache-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s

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
      - "8000:8000"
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
