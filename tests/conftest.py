import pytest

from quadstudy.study.case import CaseSpec


@pytest.fixture
def make_case():
    """A case from keyword settings (id and study filled in)."""

    def build(**settings) -> CaseSpec:
        return CaseSpec.model_validate({"id": "test", "study": "test", **settings})

    return build
