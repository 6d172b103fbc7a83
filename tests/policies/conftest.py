import pytest

from vtrl.policies import VARIANTS


@pytest.fixture(params=VARIANTS)
def variant(request) -> str:
    return request.param
