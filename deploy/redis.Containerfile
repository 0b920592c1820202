# Redis from Debian's redis-server package (7.0, built with TLS), for machines that cannot pull
# redis:7 from a registry; dev.sh deploy builds it on the same local Debian base as the image:
#   podman build -f deploy/redis.Containerfile -t localhost/shapespectra-redis:bookworm deploy
# It runs as Debian's redis user in /data, like the official image.
ARG BASE=localhost/debian-python:bookworm
FROM ${BASE}
RUN apt-get update -qq \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends redis-server redis-tools >/dev/null \
    && rm -rf /var/lib/apt/lists/* /var/cache/apt/archives/*.deb \
    && mkdir -p /data && chown redis:redis /data
WORKDIR /data
USER redis
EXPOSE 6379
CMD ["redis-server"]
# the digest of everything the build read (deploy/build-image.sh): on the final image alone
ARG INPUTS=
LABEL org.shapespectra.inputs=${INPUTS}
