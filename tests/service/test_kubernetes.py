"""The Kubernetes manifests of deploy/k8s/: every object valid against the Kubernetes schemas
(kubernetes-validate, strict: an unknown field is an error), the KEDA ScaledObject against KEDA's
CRD as generated models (cloudcoil-models-keda), and each wired to the others and to the code."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from service.settings import ServiceSettings
from store import Settings
from tests.service.test_deployment import check_command

ROOT = Path(__file__).resolve().parents[2]
K8S = ROOT / "deploy" / "k8s"
KUBERNETES_VERSION = "1.30"


def objects() -> list[dict]:
    return [doc for path in sorted(K8S.glob("*.yaml")) for doc in yaml.safe_load_all(path.read_text()) if doc]


def by_kind(kind: str) -> dict[str, dict]:
    return {o["metadata"]["name"]: o for o in objects() if o["kind"] == kind}


def containers(workload: dict) -> list[dict]:
    return workload["spec"]["template"]["spec"]["containers"]


def test_every_object_is_valid_for_kubernetes():
    import kubernetes_validate

    core = [o for o in objects() if not o["apiVersion"].startswith("keda.sh/")]
    assert {o["kind"] for o in core} == {"ConfigMap", "Secret", "Deployment", "StatefulSet", "Service"}
    for o in core:
        kubernetes_validate.validate(o, KUBERNETES_VERSION, strict=True)
    with pytest.raises(kubernetes_validate.ValidationError):  # strict: a misspelt field fails
        broken = by_kind("Deployment")["shapespectra-api"]
        broken["spec"]["template"]["spec"]["containers"][0]["readinesProbe"] = {}
        kubernetes_validate.validate(broken, KUBERNETES_VERSION, strict=True)


def test_the_scaled_object_is_valid_for_keda_and_scales_the_workers_on_the_rq_queue():
    from cloudcoil.models.keda.v1alpha1 import ScaledObject

    (scaled,) = by_kind("ScaledObject").values()
    parsed = ScaledObject.model_validate(scaled)
    # the models ignore unknown fields: what they read back must be the whole object
    assert parsed.model_dump(by_alias=True, exclude_unset=True, mode="json") == scaled
    spec = scaled["spec"]
    assert spec["scaleTargetRef"]["name"] in by_kind("Deployment")
    assert "worker" in spec["scaleTargetRef"]["name"] and spec["minReplicaCount"] == 0
    (trigger,) = spec["triggers"]
    config = by_kind("ConfigMap")["shapespectra"]["data"]
    assert trigger["type"] == "redis"
    assert trigger["metadata"]["listName"] == f"rq:queue:{config['QUEUE_NAME']}"
    assert int(trigger["metadata"]["listLength"]) >= 1
    host, port = trigger["metadata"]["address"].split(":")
    assert config["REDIS_URL"].startswith(f"redis://{host}:{port}/") and host == "shapespectra-redis-queue"
    # the queue's Redis has a password: the scaler takes it from the Secret the workers read
    from cloudcoil.models.keda.v1alpha1 import TriggerAuthentication

    authentication = by_kind("TriggerAuthentication")[trigger["authenticationRef"]["name"]]
    parsed = TriggerAuthentication.model_validate(authentication)
    assert parsed.model_dump(by_alias=True, exclude_unset=True, mode="json") == authentication
    (reference,) = authentication["spec"]["secretTargetRef"]
    assert reference["parameter"] == "password"
    assert reference["key"] in by_kind("Secret")[reference["name"]]["stringData"]


def test_both_redis_servers_take_the_password_the_api_and_the_workers_send():
    secret = by_kind("Secret")["shapespectra"]["stringData"]
    config = by_kind("ConfigMap")["shapespectra"]["data"]
    assert "REDIS_PASSWORD" in secret and "REDIS_PASSWORD" not in config
    assert "REDIS_PASSWORD" in {name.upper() for name in Settings.model_fields}
    for key in ("REDIS_URL", "CACHE_REDIS_URL"):
        assert "@" not in config[key], "a password in the URL would be in the ConfigMap"
    for s in by_kind("StatefulSet").values():
        (c,) = containers(s)
        variable = c["args"][c["args"].index("--requirepass") + 1]
        assert variable.startswith("$(") and variable.endswith(")")
        (env,) = [e for e in c["env"] if e["name"] == variable[2:-1]]
        assert env["name"] == "REDISCLI_AUTH"  # what redis-cli, the probes' command, sends
        assert env["valueFrom"]["secretKeyRef"] == {"name": "shapespectra", "key": "REDIS_PASSWORD"}
        assert c["readinessProbe"]["exec"]["command"][0] == "redis-cli"
    for name in ("shapespectra-api", "shapespectra-worker"):
        (c,) = containers(by_kind("Deployment")[name])
        assert {"secretRef": {"name": "shapespectra"}} in c["envFrom"], name


def test_the_settings_come_from_the_config_map_and_the_keys_from_the_secret():
    config = by_kind("ConfigMap")["shapespectra"]["data"]
    fields = {name.upper() for name in ServiceSettings.model_fields}  # the API's: the workers' and more
    assert set(config) <= fields, set(config) - fields
    assert {"REDIS_URL", "CACHE_REDIS_URL", "KEY_PREFIX", "QUEUE_NAME"} <= set(config)
    assert "API_KEYS" not in config and "API_KEYS" in by_kind("Secret")["shapespectra"]["stringData"]
    for key in ("REDIS_URL", "CACHE_REDIS_URL"):
        host = config[key].split("//")[1].split(":")[0]
        assert host in by_kind("Service"), key
    settings = ServiceSettings(**{k.lower(): v for k, v in config.items()})  # they parse
    assert settings.queue_name == config["QUEUE_NAME"]


def test_api_and_workers_run_real_entry_points_with_probes_and_resources():
    deployments = by_kind("Deployment")
    assert set(deployments) == {"shapespectra-api", "shapespectra-worker"}
    api, worker = (
        containers(deployments["shapespectra-api"])[0],
        containers(deployments["shapespectra-worker"])[0],
    )
    for c in (api, worker):
        check_command(c["command"])
        assert c["resources"]["requests"] and c["resources"]["limits"]["memory"]
        assert {"configMapRef": {"name": "shapespectra"}} in c["envFrom"]
    assert {"secretRef": {"name": "shapespectra"}} in api["envFrom"]
    assert {"secretRef": {"name": "shapespectra"}} in worker["envFrom"]
    assert api["readinessProbe"]["httpGet"]["path"] == "/readyz"
    assert api["livenessProbe"]["httpGet"]["path"] == "/healthz"
    assert worker["command"] == ["python", "-m", "worker"] and "readinessProbe" not in worker
    check_command(worker["livenessProbe"]["exec"]["command"])
    assert worker["livenessProbe"]["exec"]["command"][-1] == "--check"


def test_redis_for_the_queue_and_the_cache_are_stateful_sets_on_volumes():
    sets = by_kind("StatefulSet")
    assert set(sets) == {"shapespectra-redis-queue", "shapespectra-redis-cache"}
    for s in sets.values():
        (c,) = containers(s)
        check_command(c["args"])
        (claim,) = s["spec"]["volumeClaimTemplates"]
        assert {"name": claim["metadata"]["name"], "mountPath": "/data"} in c["volumeMounts"]
        assert s["spec"]["serviceName"] in by_kind("Service")
        assert c["args"][c["args"].index("--appendonly") + 1] == "yes"
    queue = containers(sets["shapespectra-redis-queue"])[0]["args"]
    cache = containers(sets["shapespectra-redis-cache"])[0]["args"]
    assert queue[queue.index("--maxmemory-policy") + 1] == "noeviction" and "--maxmemory" not in queue
    assert cache[cache.index("--maxmemory-policy") + 1] == "allkeys-lru" and "--maxmemory" in cache


def test_every_service_selects_pods_of_a_workload():
    workloads = [*by_kind("Deployment").values(), *by_kind("StatefulSet").values()]
    for name, service in by_kind("Service").items():
        selector = service["spec"]["selector"].items()
        assert any(selector <= w["spec"]["template"]["metadata"]["labels"].items() for w in workloads), name
