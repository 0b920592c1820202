# On top of docker-compose.yml for the containers tests: heartbeats and the search for abandoned
# jobs every few seconds (rq's grace is 60 s), so that a killed worker's job is retried in seconds.
x-fast-recovery: &fast-recovery
  environment:
    JOB_HEARTBEAT_SECONDS: "2"
    JOB_HEARTBEAT_GRACE_SECONDS: "4"
    MAINTENANCE_SECONDS: "3"
    JOB_RETRIES: "3"

services:
  api: *fast-recovery
  worker: *fast-recovery
