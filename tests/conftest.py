import pytest

from quadstudy.study import reading
from quadstudy.study.case import CaseSpec


@pytest.fixture(params=["libyaml", "pyyaml"])
def each_parser(request, monkeypatch):
    """The test once with libyaml's parser (skipped when PyYAML has none) and once with PyYAML's
    alone, as on a machine without libyaml: both give the same data and the same lines."""
    if request.param == "pyyaml":
        monkeypatch.setattr(reading, "_LibyamlLoader", None)
    elif reading._LibyamlLoader is None:
        pytest.skip("PyYAML is built without libyaml")
    return request.param


@pytest.fixture
def make_case():
    """A case from keyword settings (id and study filled in)."""

    def build(**settings) -> CaseSpec:
        return CaseSpec.model_validate({"id": "test", "study": "test", **settings})

    return build
