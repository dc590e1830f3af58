"""`tooluse-demo` takes a task in every form the other commands take (issue 23, item 7)."""
import pytest

from maniskill_tooluse.tasks import demo


def test_every_task_name_form_picks_its_script(monkeypatch, capsys):
    ran = []

    def fake(env_id, tool=None, seed=0):
        ran.append((env_id, seed))
        return dict(env=env_id, tool="t", steps=1, displacement=0.0, success=True, wall_time=0.0)

    monkeypatch.setattr(demo, "run_episode", fake)
    assert demo.main(["--task", "ScissorsHanging", "--task", "tape_pulling", "--task", "FishScooping-v1",
                      "--task", "scissors_hanging", "--seed", "7"]) == 0
    assert ran == [("ScissorsHanging-v1", 7), ("TapePulling-v1", 7), ("FishScooping-v1", 7)]


@pytest.mark.parametrize("argv,says", [(["--task", "Juggling"], "unknown task 'Juggling'"),
                                       (["--seed", "-1"], "--seed must be a seed in [0, 4294967295]")])
def test_bad_input_is_one_line_and_exit_2(argv, says, capsys):
    assert demo.main(argv) == 2
    err = capsys.readouterr().err
    assert says in err and err.count("\n") == 1
