"""The coordinator's page in a real browser: Playwright driving Debian's chromium against a
real `morphid serve` (token set, real Ray, real SQLite), on a home holding a tiny model
and the dataset it was trained on."""

import json
import os
import shutil
import time

import pytest
from morphid.schemas.generation import GenerateSpec
from morphid.services.recordings import recording_json, robot_trials
from morphid.trainer.config import TrainConfig
from morphid.trainer.dataset import Dataset
from morphid.trainer.training import run_training
from morphid.workers.generate import run_generation
from playwright.sync_api import sync_playwright

from tests.server import Server

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
TOKEN = "page-token"
SPEC = GenerateSpec(robots=8, seed=11, shard_size=1, babbling={"trials": 2, "steps": 2})  # one robot a shard
SCREENSHOT_ENV = "MORPHID_PAGE_SCREENSHOT"  # where to keep a screenshot of the page (docs/img)


@pytest.fixture(scope="module")
def served(ray_local, tmp_path_factory):
    home = tmp_path_factory.mktemp("page-home")
    run_generation(SPEC, str(home / "datasets" / "tiny"), "tiny")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("RAY_TRAIN_HEALTH_CHECK_INTERVAL_S", "0.1")
        run_training(
            TrainConfig(
                dataset=str(home / "datasets" / "tiny"),
                registry=str(home / "models"),
                name="tiny-om",
                epochs=2,
                width=16,
                batch_size=8,
                patience=None,
            )
        )
    server = Server(home, MORPHID_API_TOKEN=TOKEN).start()
    yield server, Dataset.open(home / "datasets" / "tiny")
    server.stop()


@pytest.fixture(scope="module")
def browser():
    """Debian's chromium, never a downloaded one (.ci/run installs it); missing, the test fails."""
    assert os.path.exists(CHROMIUM), "needs Debian's chromium: apt-get install -y chromium"
    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield chromium
        chromium.close()


@pytest.fixture
def page(served, browser):
    server, _ = served
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    tab = context.new_page()
    tab.errors = []
    tab.on("console", lambda m: m.type == "error" and tab.errors.append(m.text))
    tab.on("pageerror", lambda e: tab.errors.append(str(e)))
    started = time.perf_counter()
    tab.goto(server.url + "/")
    tab.wait_for_selector("#model-list tr[data-model='tiny-om']")
    tab.load_s = time.perf_counter() - started
    yield tab
    context.close()


def test_the_page_loads_with_no_console_errors_and_lists_what_the_home_holds(page):
    assert page.errors == []
    assert page.load_s < 5  # the bench times it alone: docs/benchmarks.md
    assert page.locator("#dataset-list tr[data-dataset='tiny']").count() == 1
    assert "actions need the token" in page.text_content("#token-state")


def test_actions_without_the_token_say_why_and_a_generate_job_runs_to_its_dataset(page):
    form = page.locator("#generate-form")
    for name, value in {"robots": "2", "trials": "1", "steps": "1", "seed": "5"}.items():
        form.locator(f"input[name={name}]").fill(value)
    form.locator("button").click()
    page.wait_for_selector("#notice.bad")
    assert "needs its API token" in page.text_content("#notice")
    page.fill("#token", TOKEN)
    page.click("#token-form button")
    form.locator("button").click()
    page.wait_for_selector("#notice:not(.bad)")
    job_id = page.text_content("#notice").split()[-1]
    row = page.locator(f"#jobs tr[data-job='{job_id}']")
    row.wait_for()
    assert row.locator("[role=progressbar]").count() == 1
    page.wait_for_selector(f"#jobs tr[data-job='{job_id}'][data-state='succeeded']", timeout=240_000)
    made = row.locator("td.made").text_content()
    assert made.startswith("generate-")
    assert row.locator("[role=progressbar]").get_attribute("aria-valuenow") == "100"
    page.wait_for_selector(f"#dataset-list tr[data-dataset='{made}']", timeout=15_000)  # listed once it succeeded


def test_a_models_metrics_show_beside_the_papers_table_and_its_plots(page):
    page.click("#model-list tr[data-model='tiny-om']")
    table = page.locator("#table-i")
    table.wait_for()
    text = table.text_content()
    assert "Acc, paper OM" in text and "0.960" in text and "0.749" in text  # Table I's OM row
    assert "Acc, ours per robot" in text
    page.wait_for_function("[...document.querySelectorAll('.plots img')].every(i => i.complete && i.naturalWidth > 0)")
    assert page.locator(".plots img").count() >= 3


def _identified(page) -> str:
    page.wait_for_selector("#identified-code, #identify-error", timeout=180_000)
    assert page.locator("#identify-error").count() == 0, page.text_content("#identify-error")
    return page.text_content("#identified-code")


def test_an_identify_drop_shows_the_right_code_and_the_classifier_beside_it(page, served, tmp_path):
    _, dataset = served
    code = dataset.robots().column("code")[3].as_py()
    recording = tmp_path / "recording.json"
    recording.write_text(json.dumps(recording_json(robot_trials(dataset, code))))
    page.fill("#token", TOKEN)
    page.click("#token-form button")
    page.select_option("#identify-model", "tiny-om")
    page.set_input_files("#recording-file", str(recording))
    assert _identified(page) == code
    page.wait_for_selector("#classifier-answer")
    assert len(page.locator("#identify-answer table.legs").all()) == 2
    charts = page.locator("#identify-clearance svg.clearance-chart")  # the evidence: the answer and its runner-up
    assert charts.count() == 2 and charts.first.get_attribute("data-code") == code
    assert charts.first.locator("polyline.leg").count() == 4
    frames = len(charts.first.locator("polyline.leg").first.get_attribute("points").split())
    trials, rows, _ = robot_trials(dataset, code)["joint_positions"].shape
    assert (rows - 1) * trials <= frames <= rows * trials  # every frame of every trial (a late clock drops the last)
    page.wait_for_selector("#identify-answer img.render", timeout=120_000)
    if os.environ.get(SCREENSHOT_ENV):
        page.click("#model-list tr[data-model='tiny-om']")
        page.click("#dataset-list tr[data-dataset='tiny']")
        page.wait_for_selector("#dataset-detail .render-box")
        page.wait_for_selector("#dataset-detail .pending", state="detached", timeout=240_000)  # every render in
        page.screenshot(path=os.environ[SCREENSHOT_ENV], full_page=True)


def test_a_parquet_shard_of_one_robot_identifies_as_that_robot(page, served):
    server, dataset = served
    shard = dataset.info.shards[0].name
    code = dataset.layout.read_shard(shard, ["code"]).column("code")[0].as_py()
    page.fill("#token", TOKEN)
    page.click("#token-form button")
    page.set_input_files("#recording-file", str(server.home / "datasets" / "tiny" / "data" / shard))
    assert _identified(page) == code
