"""One `host run --sim --feedback vision --view` shared by the HTTP and browser tests."""

import pytest
from view_helpers import start_view_run


@pytest.fixture(scope="session")
def vision_view(tmp_path_factory):
    """The bench scenario with the software camera, at real time, long enough to outlast the tests."""
    run = start_view_run("--feedback", "vision", "--duration", "600", log_dir=tmp_path_factory.mktemp("view") / "run")
    yield run
    run.stop()
