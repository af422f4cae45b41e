"""Every refusal of bad input derives from icct.errors.IcctError, so the command line maps
them in one place; internal control flow (verify.smt.Unsupported) does not."""

from __future__ import annotations

import pytest

from export.errors import ExportError
from icct.cli.common import UsageError
from icct.errors import IcctError
from icct.ir import IRError, loads
from icct.pnt.runs import RunError
from icct.train.errors import TrainError
from verify import PlantError, PropertyError, loads_properties
from verify.smt import Unsupported


@pytest.mark.parametrize(
    "cls", [IRError, PropertyError, PlantError, ExportError, TrainError, RunError, UsageError]
)
def test_every_bad_input_error_is_an_icct_error(cls: type) -> None:
    assert issubclass(cls, IcctError)
    assert not issubclass(Unsupported, IcctError)


def test_raised_errors_are_caught_as_icct_errors() -> None:
    with pytest.raises(IcctError):
        loads("{}")
    policy = loads(
        '{"format": "icct.tree", "version": 1, "name": "p", "inputs": [{"name": '
        '"x"}], "outputs": [{"name": "y"}], "actions": null, "nodes": [{"leaf": '
        '{"kind": "constant", "values": [0.0]}}], "metadata": {}}'
    )
    with pytest.raises(IcctError):
        loads_properties(policy, '[[property]]\nname = "n"\nguarantee = "z <= 1"\n')
