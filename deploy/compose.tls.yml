# On top of docker-compose.yml: TLS between every container and both Redis servers (rediss://).
#   REDIS_TLS=1 bash dev.sh deploy      makes a CA and the servers' certificate in .deploy/tls
#   docker compose -f docker-compose.yml -f deploy/compose.tls.yml up -d   (with the variables below)
# REDIS_TLS_DIR holds ca.crt, redis.crt and redis.key (a certificate for the names redis-queue and
# redis-cache, signed by ca.crt); REDIS_SCHEME must be rediss. The servers take TLS only (no plain
# port) and do not ask clients for certificates: the password authenticates them.
x-tls-redis: &tls-redis
  environment:
    REDIS_TLS_ARGS: >-
      --port 0 --tls-port 6379 --tls-cert-file /tls/redis.crt --tls-key-file /tls/redis.key
      --tls-ca-cert-file /tls/ca.crt --tls-auth-clients no
  volumes:
    - ${REDIS_TLS_DIR:?set REDIS_TLS_DIR to the folder of ca.crt, redis.crt and redis.key}:/tls:ro
  healthcheck:
    test: ["CMD", "redis-cli", "--tls", "--cacert", "/tls/ca.crt", "ping"]
    interval: 5s

x-tls-app: &tls-app
  environment:
    REDIS_CA_CERT: /tls/ca.crt
  volumes:
    - ${REDIS_TLS_DIR:?set REDIS_TLS_DIR}:/tls:ro

services:
  redis-queue: *tls-redis
  redis-cache: *tls-redis
  api: *tls-app
  worker: *tls-app
