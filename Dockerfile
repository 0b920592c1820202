# syntax=docker/dockerfile:1
# One image for the API and the workers; docker-compose.yml and deploy/k8s/ pick the command.
#   docker build -t shapespectra .                                  (python:3.11-slim from a registry)
#   bash deploy/build-image.sh                                      (a local Debian bookworm base, podman)
# BASE: any Debian-like image with python3 (3.11+) and its venv module.
# EXTRAS: the package's extras, by default `service,meshopt`: every encoder the service offers.
#   meshoptimizer ships no wheels: it is compiled in the build stage (apt-get of a C++ compiler
#   there), which the final image does not carry. With EXTRAS=service the API answers
#   compress=meshopt with a 422 naming the extra.
# CA: an optional build secret, the CA bundle pip needs where the registry is behind a proxy
#   (`--secret id=ca,src=/etc/ssl/certs/ca-certificates.crt`); used by the install step only.
ARG BASE=python:3.11-slim

# the dependencies of the project and its EXTRAS, read from pyproject.toml: a stage of its own, so
# that the layer that installs them is keyed by the list alone (a change of the code, or of
# pyproject.toml's other tables, reinstalls only the project: seconds, not minutes)
FROM ${BASE} AS requirements
ARG EXTRAS=service,meshopt
COPY pyproject.toml deploy/requirements.py /src/
RUN python3 /src/requirements.py /src/pyproject.toml "${EXTRAS}" > /requirements.txt

FROM ${BASE} AS dependencies
ARG EXTRAS=service,meshopt
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN case ",${EXTRAS}," in *,meshopt,*) \
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
            g++ make python3-dev >/dev/null ;; \
    esac
RUN python3 -m venv /opt/venv
COPY --from=requirements /requirements.txt /tmp/requirements.txt
# the versions of deploy/requirements.lock (deploy/lock.sh makes it)
COPY deploy/requirements.lock /tmp/requirements.lock
# wheels only, but for meshoptimizer where EXTRAS asks for it
RUN --mount=type=secret,id=ca,required=false \
    if [ -s /run/secrets/ca ]; then export PIP_CERT=/run/secrets/ca; fi; \
    case ",${EXTRAS}," in *,meshopt,*) binary="--only-binary :all: --no-binary meshoptimizer" ;; *) binary="--only-binary :all:" ;; esac; \
    /opt/venv/bin/pip install $binary --upgrade pip \
    && /opt/venv/bin/pip install $binary -r /tmp/requirements.txt -c /tmp/requirements.lock

# the project's own wheel, built beside the dependencies' venv, not in it
FROM dependencies AS wheel
WORKDIR /src
COPY pyproject.toml ./
COPY README.md ./
COPY shapespectra ./shapespectra
COPY store ./store
COPY service ./service
COPY worker ./worker
COPY supervisor ./supervisor
RUN --mount=type=secret,id=ca,required=false \
    if [ -s /run/secrets/ca ]; then export PIP_CERT=/run/secrets/ca; fi; \
    /opt/venv/bin/pip wheel --no-deps --only-binary :all: -w /wheel .

FROM ${BASE}
ENV PYTHONUNBUFFERED=1 PATH=/opt/venv/bin:$PATH
RUN useradd --system --uid 10001 --create-home --home-dir /home/shapespectra shapespectra
# the dependencies' venv (1.8 GB) a layer of its own, which a change of the code leaves as it was;
# the project's wheel on top, and pip gone from the image's venv
COPY --from=dependencies /opt/venv /opt/venv
COPY --from=wheel /wheel /tmp/wheel
RUN /opt/venv/bin/pip install --no-cache-dir --no-index --no-deps /tmp/wheel/*.whl \
    && /opt/venv/bin/pip check && /opt/venv/bin/pip uninstall -q -y pip && rm -rf /tmp/wheel
USER 10001
WORKDIR /home/shapespectra
# numba's compiled kernels (the flows' by warm_up, the API's GLB normals and untangling), in the
# user's cache (~/.cache/numba): a container starts warm on a CPU of the building machine's kind
# (without them each container compiled for 20-40 s at its start, the API and every worker at
# once); on another CPU numba sees the difference and compiles again
RUN python -c "from shapespectra.decomposition import compile_kernels; compile_kernels()" \
    && test -d /home/shapespectra/.cache/numba
EXPOSE 8000
# the API's liveness; the worker containers override it (`python -m worker --check`)
HEALTHCHECK --interval=10s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=3)"]
CMD ["uvicorn", "service.asgi:app", "--host", "0.0.0.0", "--port", "8000"]
# the digest of everything the build read (deploy/build-image.sh): on the final image alone
ARG INPUTS=
LABEL org.shapespectra.inputs=${INPUTS}
