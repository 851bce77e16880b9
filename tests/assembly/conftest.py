"""A skill learned from one KTC demonstration in the twin, shared by the assembly tests."""

import pytest

from hrca.experiments.generalization import demonstrate_and_learn


@pytest.fixture(scope="session")
def skill(tmp_path_factory):
    return demonstrate_and_learn(tmp_path_factory.mktemp("taught"))
