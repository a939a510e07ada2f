"""schemathesis against a live `onboard run --sim` over real HTTP on 127.0.0.1: the API's own OpenAPI schema
(the mission upload's text body in it) drives the requests, and every check schemathesis has runs on the answers.

Bounded: at most ``MAX_EXAMPLES`` generated cases per operation and phase, deterministic generation (the same
cases every run, no example database), one worker, a request timeout, and a wall-clock limit on the whole run.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from apiproc import RunnerProcess

MAX_EXAMPLES = 10
#: where the API checks more than JSON Schema can say, a schema-valid request may still be refused with 400: a
#: mission's text is valid only when it parses as a mission within the limits, and landing parameters are checked
#: against each other (min_descent_m_s at most max_descent_m_s). For those two operations only, 400 counts as an
#: accepted answer to positive data; every other check runs unchanged, everywhere.
CONFIG = """
[[operations]]
include-path = "/api/mission"
include-method = "PUT"
checks.positive_data_acceptance.expected-statuses = ["2xx", "400", "401", "403", "404", "409", "429", "5xx"]

[[operations]]
include-path = "/api/params"
include-method = "PATCH"
checks.positive_data_acceptance.expected-statuses = ["2xx", "400", "401", "403", "404", "409", "429", "5xx"]
"""


@pytest.fixture(scope="module")
def runner(tmp_path_factory):
    r = RunnerProcess(tmp_path_factory.mktemp("api-schema"), camera="none")
    yield r
    r.stop()


def test_schemathesis_finds_no_server_error_and_no_schema_violation(runner, tmp_path) -> None:
    config = tmp_path / "schemathesis.toml"
    config.write_text(CONFIG)
    st = Path(sys.executable).parent / "st"
    done = subprocess.run(
        [str(st), "--config-file", str(config), "run", runner.url + "/openapi.json",
         "--header", f"Authorization: Bearer {runner.token}", "--checks", "all",
         "--phases", "examples,coverage,fuzzing", "--max-examples", str(MAX_EXAMPLES), "--generation-deterministic",
         "--workers", "1", "--request-timeout", "30", "--no-color", "--report", "junit",
         "--report-junit-path", str(tmp_path / "junit.xml")],
        capture_output=True, text=True, cwd=tmp_path, timeout=600)
    out = done.stdout + done.stderr
    assert done.returncode == 0, out[-6000:]
    # every operation of the schema was tried (the docs and the stream are not in it), with generated cases
    assert "Tested: 11" in out, out[-3000:]
    m = re.search(r"(\d+) generated, (\d+) passed", out)
    assert m and int(m.group(1)) == int(m.group(2)) >= 100, out[-3000:]
    # and the API still answers
    with runner.client() as c:
        assert c.status()["simulated"] is True
