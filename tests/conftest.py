import os
import pathlib

import pytest

SHARED = pathlib.Path(__file__).resolve().parents[1].parent / "shared"
EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture
def shared_data() -> pathlib.Path:
    """../shared/data, or a skip with the reason when the checkout has no ../shared beside it."""
    d = SHARED / "data"
    if not d.is_dir():
        pytest.skip(f"third-party test data not found at {d} (../shared is absent)")
    return d


def backend_names() -> list[str]:
    from voxcegar.core import plugins
    return sorted(plugins.backends())


def require_backend(name: str):
    """The backend class, or a skip with its reason; under CI a missing backend fails."""
    from voxcegar.core import plugins
    cls = plugins.backends()[name]
    ok, why = cls.availability()
    if not ok:
        if os.environ.get("CI") == "true" and name in ("nusmv", "bmc", "explicit"):
            pytest.fail(f"backend {name} must be available under CI: {why}")
        pytest.skip(f"backend {name} not available: {why}")
    return cls
