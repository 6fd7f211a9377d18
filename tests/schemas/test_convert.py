"""schemas.convert.output_to_result: the PlanResult model, and the JSON document it dumps to."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from pydantic import ValidationError

from pcg.model import Certificate, PlanOutput, Proof, Stats, Step, Undecided
from pcg.model import Diagnosis as PlanDiagnosis
from schemas.convert import output_to_result, request_to_input
from schemas.request import PlanRequest
from schemas.result import Diagnosis, PlanResult, PlanStep

PLAN_DIAGNOSIS = PlanDiagnosis([1, 2], [3, 4], [3, 4], 600.0, [280.0, 310.0, 330.0], False, "no")
DIAGNOSIS = {
    "reached_walls": [1, 2],
    "never_reached_walls": [3, 4],
    "target_walls_not_reached": [3, 4],
    "closest_distance": 600.0,
    "closest_posture": [280.0, 310.0, 330.0],
    "finer_may_help": False,
    "message": "no",
}


def _stats() -> Stats:
    return Stats(
        cells=np.int64(2),
        convex_sets=3,
        cubes=4,
        subcubes=4,
        graph_nodes=6,
        graph_edges=5,
        seconds={"cells": np.float64(0.25), "search": 0.5},
        mode="auto",
        detail={"levels": (1, np.int32(2)), "width": np.float32(0.5), "gap": float("nan")},
    )


def _step(s2: float, moved: int | None) -> Step:
    return Step(
        footholds=np.array([280.0, s2, 330.0]),
        points=np.array([[-40.0, 20.0], [40.0, s2 - 300.0], [40.0, 30.0]]),
        walls=(1, 2, 2),
        moved_limb=None if moved is None else np.int64(moved),
        segments=np.array([[280.0, 280.0], [s2 - 5.0, s2 + 5.0], [330.0, 330.0]]),
    )


FOUND = PlanOutput(
    "found",
    [_step(310.0, None), _step(350.0, 2)],
    _stats(),
    certificate=Certificate(np.int64(1), np.bool_(True), np.float64(7.5)),
)

FOUND_JSON = (
    '{"status":"found","exchanges":1,"steps":['
    '{"footholds":[280.0,310.0,330.0],"points":[[-40.0,20.0],[40.0,10.0],[40.0,30.0]],'
    '"walls":[1,2,2],"moved_limb":null,"segments":[[280.0,280.0],[305.0,315.0],[330.0,330.0]]},'
    '{"footholds":[280.0,350.0,330.0],"points":[[-40.0,20.0],[40.0,50.0],[40.0,30.0]],'
    '"walls":[1,2,2],"moved_limb":2,"segments":[[280.0,280.0],[345.0,355.0],[330.0,330.0]]}],'
    '"stats":{"cells":2,"convex_sets":3,"cubes":4,"subcubes":4,"graph_nodes":6,"graph_edges":5,'
    '"seconds":{"cells":0.25,"search":0.5},"mode":"auto",'
    '"detail":{"levels":[1,2],"width":0.5,"gap":null}},'
    '"diagnosis":null,"certificate":{"lower_bound":1,"optimal":true,"resolution":7.5},'
    '"proof":null,"undecided":null}'
)
"""The plan JSON of FOUND, byte for byte: field order, integers and nulls as the contract has
them (numpy scalars become plain numbers, NaN in the details null)."""


def _json(result: PlanResult) -> str:
    return json.dumps(result.model_dump(mode="json"), allow_nan=False, separators=(",", ":"))


def test_a_gait_becomes_a_plan_result_with_the_contract_json() -> None:
    result = output_to_result(FOUND)
    assert isinstance(result, PlanResult)
    assert result.exchanges == 1 and result.certificate is not None
    assert isinstance(result.steps[0], PlanStep) and result.steps[1].moved_limb == 2
    assert _json(result) == FOUND_JSON
    # The document reads back into the same model.
    assert _json(PlanResult.model_validate_json(FOUND_JSON)) == FOUND_JSON


def test_a_proof_of_no_path() -> None:
    proof = Proof(
        "disconnected",
        np.float64(15.0),
        np.int64(40),
        (1, 2),
        np.zeros((1, 3)),
        np.ones((1, 3)),
        np.zeros((1, 3), int),
    )
    output = PlanOutput("no_path", [], _stats(), diagnosis=PLAN_DIAGNOSIS, proof=proof)
    result = output_to_result(output)
    assert isinstance(result.diagnosis, Diagnosis)
    document = result.model_dump(mode="json")
    assert document["exchanges"] is None and document["steps"] == []
    assert document["proof"] == {
        "kind": "disconnected",
        "resolution": 15.0,
        "boxes": 40,
        "reached_walls": [1, 2],
    }
    assert document["diagnosis"] == DIAGNOSIS
    assert list(document["diagnosis"]) == list(DIAGNOSIS)  # the planner's order stays
    assert document["certificate"] is None and document["undecided"] is None


def test_undecided_keeps_the_reason_and_extra_diagnosis_fields() -> None:
    diagnosis = dataclasses.replace(PLAN_DIAGNOSIS, finer_may_help=True)
    undecided = Undecided("time_budget", np.int64(4), "a larger budget may decide it")
    output = PlanOutput("undecided", [], _stats(), diagnosis=diagnosis, undecided=undecided)
    document = output_to_result(output).model_dump(mode="json")
    assert document["undecided"] == {
        "reason": "time_budget",
        "lower_bound": 4,
        "message": "a larger budget may decide it",
    }
    assert document["diagnosis"]["finer_may_help"] is True
    # The contract's Diagnosis allows fields beyond its own (a newer planner's).
    assert Diagnosis.model_validate({**DIAGNOSIS, "grid": 3}).model_dump()["grid"] == 3
    assert json.loads(_json(output_to_result(output))) == document


def test_an_output_outside_the_contract_is_refused() -> None:
    undecided = Undecided("bored", None, "?")
    with pytest.raises(ValueError, match="reason"):
        output_to_result(PlanOutput("undecided", [], _stats(), undecided=undecided))


def test_start_and_target_walls_reach_the_planner_input() -> None:
    base = {
        "tunnel": {
            "walls": [{"start": [-40, 300], "end": [-40, 0]}, {"start": [40, 0], "end": [40, 300]}]
        },
        "friction": 0.5,
        "robot_radius": 60.0,
        "start": [300, 310, 330],
        "target": [30, 560, 580],
    }
    plain = request_to_input(PlanRequest.model_validate(base))
    assert plain.start_walls is None and plain.target_walls is None
    named = request_to_input(
        PlanRequest.model_validate({**base, "start_walls": [1, 2, 2], "target_walls": [1, 2, 2]})
    )
    assert named.start_walls == (1, 2, 2) and named.target_walls == (1, 2, 2)
    for bad in ([0, 2, 2], [1, 2], [1, 2, "2"], [1.0, 2, 2], [True, 2, 2]):
        with pytest.raises(ValidationError) as err:
            PlanRequest.model_validate({**base, "start_walls": bad})
        assert err.value.errors()[0]["loc"][0] == "start_walls"
