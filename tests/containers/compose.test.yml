# On top of docker-compose.yml for the containers tests: heartbeats and the search for abandoned
# jobs every few seconds (rq's grace is 60 s), so that a killed worker's job is retried in seconds;
# one thread each for MKL and OpenBLAS, as docs/deployment.md says for as many workers as cores
# (two here, beside the suite's other processes: their idle threads would spin on the cores)
x-fast-recovery: &fast-recovery
  environment:
    JOB_HEARTBEAT_SECONDS: "2"
    JOB_HEARTBEAT_GRACE_SECONDS: "4"
    MAINTENANCE_SECONDS: "3"
    JOB_RETRIES: "3"
    MKL_NUM_THREADS: "1"
    OPENBLAS_NUM_THREADS: "1"

services:
  api: *fast-recovery
  worker: *fast-recovery
