"""The mutation bench's pure parts: which tests mirror a module, mutmut's verdicts read into the
table, the score, the progress lines. No mutation run here: that is ``pico bench mutation``."""

import json
import tomllib

import pytest

from pico.mutation_bench import (
    ROOT,
    MutationError,
    ProgressNotes,
    default_modules,
    format_survivors,
    format_table,
    function_of,
    mirror_tests,
    module_path,
    mutation_score,
    mutmut_table,
    plan,
    read_result,
    selected_path,
    short_diff,
)

# a `.meta` as mutmut 3 writes it (mutants/pico/evaluation.py.meta), cut down to what is read
META = {
    "exit_code_by_key": {
        "pico.evaluation.x_finish_line__mutmut_1": 0,
        "pico.evaluation.x_finish_line__mutmut_2": 1,
        "pico.evaluation.x_finish_line__mutmut_3": 1,
        "pico.evaluation.x_past_finish__mutmut_16": 0,
        "pico.evaluation.x_recovery_s__mutmut_1": 33,
        "pico.evaluation.x_recovery_s__mutmut_2": 33,
        "pico.evaluation.xǁStandStillǁupdate__mutmut_1": 33,
        "pico.evaluation.x_clear__mutmut_4": -24,  # SIGXCPU: a timeout
        "pico.evaluation.x_clear__mutmut_5": 3,  # pytest's internal error: a kill
        "pico.evaluation.x_clear__mutmut_6": None,  # not checked: out of the score
    },
    "source_span_by_key": {
        "pico.evaluation.x_finish_line__mutmut_1": [31, 7, 31, 58],
        "pico.evaluation.x_past_finish__mutmut_16": [48, 11, 48, 40],
    },
}
DIFF = """--- pico/evaluation.py
+++ pico/evaluation.py
@@ -1,6 +1,6 @@
 def finish_line(world: World) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
-    if world.sim.finish is None or world.sim.start is None:
+    if world.sim.finish is None and world.sim.start is None:
         raise ValueError(f"{world.source}: an escape world needs sim.finish and sim.start")"""


def test_a_module_of_common_pico_or_worlds_is_mirrored_by_its_own_test_file():
    assert mirror_tests("common/geometry.py") == ["tests/common/test_geometry.py"]
    assert mirror_tests("pico/evaluation.py") == ["tests/pico/test_evaluation.py"]
    assert mirror_tests("worlds/escape.py") == ["tests/worlds/test_escape.py"]


def test_a_service_module_is_mirrored_by_its_services_tests_but_the_shells():
    tests = mirror_tests("services/planner/costmap.py")
    assert "tests/planner/test_costmap.py" in tests and "tests/planner/test_planner.py" in tests
    assert "tests/planner/test_service.py" not in tests  # real Zenoh: the shell's
    assert all(t.startswith("tests/planner/test_") for t in tests)
    viewer = mirror_tests("services/viewer/timeline.py")
    assert viewer == [  # not the browser's, the replay's nor the service's
        "tests/viewer/test_timeline.py",
        "tests/viewer/test_timeline_parts.py",
        "tests/viewer/test_video.py",
    ]


def test_a_module_without_a_mirror_is_refused_naming_the_way_out(tmp_path):
    (tmp_path / "common").mkdir()
    (tmp_path / "common" / "tick.py").write_text("")
    with pytest.raises(MutationError, match=r"common/tick.py: no tests mirror it; .*--tests"):
        mirror_tests("common/tick.py", tmp_path)


def test_paths_are_checked_and_made_relative_to_the_root(tmp_path):
    assert module_path("common/geometry.py", cwd=tmp_path) == "common/geometry.py"
    assert module_path(str(ROOT / "pico" / "evaluation.py")) == "pico/evaluation.py"
    assert module_path("geometry.py", cwd=ROOT / "common") == "common/geometry.py"
    with pytest.raises(MutationError, match=r"common/nope\.py: no such module"):
        module_path("common/nope.py", cwd=tmp_path)
    with pytest.raises(MutationError, match="not a module of"):
        module_path("pyproject.toml", cwd=tmp_path)
    assert selected_path("tests/planner", cwd=tmp_path) == "tests/planner"
    node = "tests/common/test_geometry.py::test_wrap_angle"
    assert selected_path(node, cwd=tmp_path) == node
    with pytest.raises(MutationError, match="no such test file"):
        selected_path("tests/nope.py", cwd=tmp_path)
    with pytest.raises(MutationError, match="not under tests/"):
        selected_path("common", cwd=tmp_path)


def test_the_plan_gives_every_module_its_tests_and_given_tests_replace_them():
    assert plan(["common/geometry.py"], None) == [
        ("common/geometry.py", ["tests/common/test_geometry.py"])
    ]
    given = plan(["common/geometry.py", "pico/evaluation.py"], ["tests/common"])
    assert [tests for _, tests in given] == [["tests/common"], ["tests/common"]]


def test_the_default_modules_are_the_pure_algorithms_not_the_shells():
    modules = default_modules()
    assert modules[:5] == [f"common/{n}.py" for n in ("features", "geometry", "raycast", "world",
                                                      "messages")]  # fmt: skip
    assert "services/planner/costmap.py" in modules and modules[-1] == "pico/evaluation.py"
    assert not [m for m in modules if m.endswith(("/service.py", "__init__.py", "__main__.py"))]


def test_the_mutmut_table_is_toml_that_mutates_one_file_over_every_package():
    text = "[project]\nname = 'x'\n" + mutmut_table("common/geometry.py", ["tests/common/x.py"])
    table = tomllib.loads(text)["tool"]["mutmut"]
    assert table["source_paths"] == ["common", "worlds", "services", "pico"]
    assert table["also_copy"] == ["deploy"]  # the profiles, which the supervisor's tests read
    assert table["only_mutate"] == ["common/geometry.py"]
    assert table["pytest_add_cli_args_test_selection"] == ["tests/common/x.py"]


def test_the_verdicts_are_counted_and_the_survivors_found_by_line():
    result = read_result(META, "pico/evaluation.py", ["tests/pico/test_evaluation.py"])
    assert result.counts == {
        "killed": 3, "survived": 2, "no tests": 3, "timeout": 1, "not checked": 1,
    }  # fmt: skip
    assert (result.mutants, result.other) == (10, 1)
    assert result.score == pytest.approx(100 * 4 / 9)  # killed + timeout over the judged
    assert [(s.function, s.line) for s in result.survivors] == [
        ("finish_line", 31),
        ("past_finish", 48),
    ]
    assert result.untested == {"StandStill.update": 1, "recovery_s": 2}
    assert result.timed_out == ["pico.evaluation.x_clear__mutmut_4"]


def test_the_score_counts_timeouts_as_caught_and_the_untested_as_missed():
    assert mutation_score({"killed": 8, "timeout": 1, "survived": 1}) == 90.0
    assert mutation_score({"killed": 5, "no tests": 5, "skipped": 7}) == 50.0
    assert mutation_score({"killed": 0, "survived": 0}) is None  # nothing judged


def test_a_mutants_name_gives_its_function_or_method():
    module = "pico/evaluation.py"
    assert function_of("pico.evaluation.x_finish_line__mutmut_12", module) == "finish_line"
    assert function_of("pico.evaluation.x__clear__mutmut_4", module) == "_clear"
    method = "pico.evaluation.xǁStandStillǁupdate__mutmut_1"
    assert function_of(method, module) == "StandStill.update"


def test_the_short_diff_keeps_the_changed_lines_without_indentation():
    assert short_diff(DIFF) == [
        "- if world.sim.finish is None or world.sim.start is None:",
        "+ if world.sim.finish is None and world.sim.start is None:",
    ]
    assert short_diff("-" + "x" * 200, width=20) == ["- " + "x" * 15 + "..."]


def test_the_table_has_a_row_per_module_and_the_survivors_their_place_and_diff():
    result = read_result(META, "pico/evaluation.py", [])
    result.seconds = 185.0
    result.survivors[0].diff = short_diff(DIFF)
    lines = format_table([result]).splitlines()
    assert lines[0] == (
        "| module | mutants | killed | survived | no tests | timeout | score % | time |"
    )
    assert lines[2] == "| `pico/evaluation.py` | 10 | 3 | 2 | 3 | 1 | 44.4 | 3:05 |"
    listing = format_survivors(result)
    assert listing[0] == "surviving mutants of pico/evaluation.py: 2"
    assert listing[1] == "  pico/evaluation.py:31 finish_line (x_finish_line__mutmut_1)"
    assert listing[2] == "      - if world.sim.finish is None or world.sim.start is None:"
    untested = "StandStill.update (1), recovery_s (2)"
    assert listing[-3] == f"  no selected test calls (mutants): {untested}"
    assert listing[-2] == "  timed out (caught): x_clear__mutmut_4"
    assert listing[-1] == "  other verdicts: {'not checked': 1}"


def test_a_failed_module_says_so_in_its_row():
    result = read_result({"exit_code_by_key": {}}, "common/geometry.py", [])
    result.error = "mutmut exit 1"
    assert (
        format_table([result])
        .splitlines()[2]
        .startswith("| `common/geometry.py` | failed: mutmut exit 1 |")
    )


def test_mutmuts_spinner_becomes_a_line_per_phase_and_a_count_now_and_then():
    now = [0.0]
    notes = ProgressNotes(step=25, every_s=60.0, clock=lambda: now[0])
    said = [notes.feed(p) for p in ("⠋ Running stats", "⠙ Running stats", "⠹ Running stats")]
    assert said == ["    Running stats", None, None]

    def count(done: int, killed: int) -> str:
        return f"⠇ {done}/100  🎉 {killed} 🫥 0  ⏰ 0  🤔 0  🙁 {done - killed}  🔇 0  🧙 0"

    assert notes.feed(count(0, 0)) == (
        "    0/100 mutants checked (0:00): 0 killed, 0 survived, 0 no tests, 0 timeout"
    )
    assert notes.feed(count(10, 9)) is None  # under the next 25 %
    assert notes.feed(count(26, 20)) is not None
    now[0] = 61.0
    assert notes.feed(count(27, 21)) == (  # a minute since the last line
        "    27/100 mutants checked (1:01): 21 killed, 6 survived, 0 no tests, 0 timeout"
    )


def test_the_report_is_json_with_the_score_per_module():
    from pico.mutation_bench import report_json

    result = read_result(META, "pico/evaluation.py", [])
    report = json.loads(json.dumps(report_json([result], "3.10.0"), ensure_ascii=False))
    assert report["tool"] == "mutmut 3.10.0"
    (module,) = report["modules"]
    assert module["module"] == "pico/evaluation.py" and module["mutants"] == 10
    assert module["score"] == pytest.approx(100 * 4 / 9)
    assert module["survivors"][0]["line"] == 31


def test_survivors_on_one_line_keep_mutmuts_numbers_in_order():
    names = [f"common.geometry.x_wrap_angles__mutmut_{k}" for k in (11, 9, 10)]
    meta = {
        "exit_code_by_key": dict.fromkeys(names, 0),
        "source_span_by_key": {key: [34, 10, 34, 20] for key in names},
    }
    result = read_result(meta, "common/geometry.py", [])
    assert [s.name.rsplit("_", 1)[-1] for s in result.survivors] == ["9", "10", "11"]


def test_no_mutmut_or_a_bad_path_is_one_line_and_exit_2_before_anything_runs(
    monkeypatch, capsys, tmp_path
):
    import importlib.util

    from pico import mutation_bench

    report = tmp_path / "r.json"
    assert mutation_bench.run_mutation_bench(["common/nope.py"], None, report) == 2
    assert capsys.readouterr().err == "pico: common/nope.py: no such module\n"
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    assert mutation_bench.run_mutation_bench(["common/geometry.py"], None, report) == 2
    err = capsys.readouterr().err
    assert err.startswith("pico: mutmut is not installed: pip install") and err.count("\n") == 1
    assert not report.exists()
