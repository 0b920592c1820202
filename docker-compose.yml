# Deployment: Redis, the API and the workers. Scale workers with
#   docker compose up --scale worker=4
services:
  redis:
    image: redis:7
    command:
      - redis-server
      - --appendonly
      - "yes"
      - --maxmemory
      - 4gb
      - --maxmemory-policy
      - allkeys-lru
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s

  api:
    build: .
    command: ["uvicorn", "service.asgi:app", "--host", "0.0.0.0", "--port", "8000", "--workers", "2"]
    environment:
      REDIS_URL: redis://redis:6379/0
      CORS_ORIGINS: "[]"
    ports:
      - "8000:8000"
    depends_on:
      redis:
        condition: service_healthy

  worker:
    build: .
    command: ["python", "-m", "worker"]
    environment:
      REDIS_URL: redis://redis:6379/0
    depends_on:
      redis:
        condition: service_healthy

volumes:
  redis-data:
