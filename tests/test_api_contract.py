"""What a real coordinator promises at its edges: the OpenAPI document it serves, typed
training options, 413 for any body over the limit, errors that name no server path,
renders bounded by a 503."""

from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from morphid.schemas.training import TrainingOptions

from tests.server import Server

TOKEN = "contract-token"
CODES = ("10_9_3_11_6_0_1_0_9_0_11_0_14_3_9_1", "6_2_4_6_15_0_11_1_19_0_1_11_9_10_8_6")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("home"), MORPHID_API_TOKEN=TOKEN, MORPHID_RENDER_CONCURRENCY="1").start()
    yield s
    s.stop()


@pytest.fixture(scope="module")
def openapi(server) -> dict:
    return httpx.get(f"{server.url}/openapi.json").json()


def _operations(openapi: dict):
    for path, operations in openapi["paths"].items():
        for method, operation in operations.items():
            yield method, path, operation


def test_every_post_declares_the_bearer_scheme_and_its_401(openapi):
    scheme = openapi["components"]["securitySchemes"]["HTTPBearer"]
    assert (scheme["type"], scheme["scheme"]) == ("http", "bearer")
    posts = [(path, op) for method, path, op in _operations(openapi) if method == "post"]
    assert len(posts) == 6
    for path, operation in posts:
        assert operation["security"] == [{"HTTPBearer": []}], path
        assert {"401", "413", "422"} <= set(operation["responses"]), path
    assert {"409"} <= set(openapi["paths"]["/v1/jobs"]["post"]["responses"])
    assert {"404", "409"} <= set(openapi["paths"]["/v1/jobs/{job_id}/cancel"]["post"]["responses"])


def test_ids_carry_the_patterns_the_server_enforces(server, openapi):
    def path_schema(path: str) -> dict:
        return next(p["schema"] for p in openapi["paths"][path]["get"]["parameters"] if p["in"] == "path")

    assert path_schema("/v1/jobs/{job_id}")["pattern"].startswith("^[0-9a-f]{8}-")
    assert path_schema("/v1/datasets/{dataset_id}")["maxLength"] == 64
    assert path_schema("/v1/models/{name}")["pattern"] == path_schema("/v1/datasets/{dataset_id}")["pattern"]
    assert path_schema("/v1/robots/{code}/urdf")["pattern"] == r"^[0-9]+(_[0-9]+){15}$"
    for bad in ("/v1/jobs/nope", "/v1/datasets/a..b", "/v1/models/a..b", f"/v1/robots/+{CODES[0]}/urdf"):
        assert httpx.get(f"{server.url}{bad}").status_code == 422, bad


def test_datasets_and_models_have_response_models(openapi):
    def schema(path: str) -> dict:
        return openapi["paths"][path]["get"]["responses"]["200"]["content"]["application/json"]["schema"]

    assert schema("/v1/datasets/{dataset_id}") == {"$ref": "#/components/schemas/DatasetView"}
    assert schema("/v1/models/{name}") == {"$ref": "#/components/schemas/ModelView"}
    assert schema("/v1/datasets")["items"] == {"$ref": "#/components/schemas/DatasetSummary"}
    assert schema("/v1/models")["items"] == {"$ref": "#/components/schemas/ModelSummary"}
    assert "root" not in openapi["components"]["schemas"]["ModelDataset"]["properties"]  # a server path


def test_training_options_are_typed_with_descriptions_defaults_and_bounds(openapi):
    options = openapi["components"]["schemas"]["TrainingOptions"]["properties"]
    assert set(options) == set(TrainingOptions.model_fields)
    assert all(option.get("description") for option in options.values())
    assert (options["epochs"]["default"], options["epochs"]["minimum"]) == (30, 1)
    assert options["learning_rate"]["exclusiveMinimum"] == 0 and options["dropout"]["exclusiveMaximum"] == 1
    assert "stats-mlp" in options["architecture"]["enum"]
    train = openapi["components"]["schemas"]["TrainJob"]["properties"]["training"]
    assert train["$ref"] == "#/components/schemas/TrainingOptions"


@pytest.mark.parametrize(
    ("training", "named"),
    [
        ({"epochs": 0}, "epochs"),
        ({"monitor": "val_acc"}, "monitor"),
        ({"epoch": 3}, "epoch"),
        ({"name": "a..b"}, "name"),
    ],
)
def test_a_bad_training_option_is_a_422_naming_it(server, training, named):
    bad = httpx.post(
        f"{server.url}/v1/jobs",
        json={"kind": "train", "dataset_id": "tiny", "training": training},
        headers={"Authorization": f"Bearer {TOKEN}"},
    )
    assert bad.status_code == 422
    (error,) = bad.json()["detail"]
    assert error["loc"][-2:] == ["training", named]


def test_a_chunked_body_over_the_limit_is_413(server):
    def chunks():
        for _ in range(40):
            yield b"x" * 50_000  # 2 MB in all, no Content-Length

    response = httpx.post(
        f"{server.url}/v1/jobs",
        content=chunks(),
        headers={"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"},
    )
    assert response.status_code == 413 and "limit" in response.json()["detail"]


def test_not_found_names_no_server_path(server):
    response = httpx.get(f"{server.url}/v1/models/nothing-here")
    assert response.status_code == 404 and "nothing-here" in response.text
    assert str(server.home) not in response.text and "/models" not in response.text


def test_a_render_beyond_the_slots_is_503_with_retry_after(server):
    with ThreadPoolExecutor(2) as pool:
        responses = list(
            pool.map(lambda code: httpx.get(f"{server.url}/v1/robots/{code}/image.png", timeout=120), CODES)
        )
    assert sorted(r.status_code for r in responses) == [200, 503], [r.text[:200] for r in responses]
    busy = next(r for r in responses if r.status_code == 503)
    assert busy.headers["retry-after"] == "10" and "renders are running" in busy.json()["detail"]
    assert httpx.get(f"{server.url}/healthz").json() == {"status": "ok"}
