"""`atg evaluate`: unseen seeds, independent episodes, crashes survived, interrupted runs resumed."""

import json

import pytest

from atg_maniskill.policy.config import EvaluateConfig
from atg_maniskill.policy.rollout import EVAL_SEED_OFFSET, episode_log_header, evaluate
from atg_maniskill.process_pool import LocalPool


def test_evaluate_rolls_the_policy_out_on_unseen_seeds_and_writes_json(smoke_checkpoint, tmp_path):
    out, summary = smoke_checkpoint
    report = evaluate(EvaluateConfig(out, episodes=1, seed=2, out=tmp_path / "eval.json", progress=False))
    assert report == json.loads((tmp_path / "eval.json").read_text())
    [episode] = report["per_episode"]
    assert episode["seed"] == EVAL_SEED_OFFSET + 20_000 and episode["seed"] >= 2_000_000
    assert episode["steps"] == report["max_steps"] == int(2 * summary["mean_episode_length"])
    assert isinstance(episode["success_once"], bool) and report["success_once"] in (0.0, 1.0)
    # button pressing's one subtask is its success condition
    assert episode["subtask_once"] == {"subtask_0_press": episode["success_once"]}
    assert report["subtask_once"] == {"subtask_0_press": report["success_once"]}
    assert report["crashed"] == 0 and list(tmp_path.iterdir()) == [tmp_path / "eval.json"]  # no episode log left


def test_a_crashing_episode_is_a_failure_and_the_others_are_as_without_it(smoke_checkpoint, tmp_path, monkeypatch):
    out, _ = smoke_checkpoint
    monkeypatch.setenv("ATG_CRASH_AT", "1")  # the worker running episode 1 dies of SIGSEGV
    crashed = evaluate(EvaluateConfig(out, episodes=3, seed=2, workers=2, out=tmp_path / "a.json", progress=False))
    monkeypatch.delenv("ATG_CRASH_AT")
    clean = evaluate(EvaluateConfig(out, episodes=3, seed=2, workers=1, out=tmp_path / "b.json", progress=False))
    episodes = crashed["per_episode"]
    assert [e["episode"] for e in episodes] == [0, 1, 2] and crashed["crashed"] == 1
    assert "exit code -11" in episodes[1]["crashed"] and not episodes[1]["success_once"]
    assert list(crashed["subtask_once"]) == ["subtask_0_press"]  # a crashed episode reached no subtask
    assert "crashed" not in clean["per_episode"][1]
    # episodes depend on their own seed only: not on the worker count, the order, or a crash beside them
    assert [episodes[0], episodes[2]] == [clean["per_episode"][0], clean["per_episode"][2]]


def test_an_interrupted_evaluation_resumes_from_its_finished_episodes(smoke_checkpoint, tmp_path, monkeypatch):
    out, _ = smoke_checkpoint
    result = tmp_path / "eval.json"
    next_result = LocalPool.next_result
    calls = []

    def interrupted_after_one(pool):
        if calls:
            raise KeyboardInterrupt
        calls.append(1)
        return next_result(pool)

    monkeypatch.setattr(LocalPool, "next_result", interrupted_after_one)
    with pytest.raises(KeyboardInterrupt):
        evaluate(EvaluateConfig(out, episodes=2, seed=2, out=result, progress=False))
    log = tmp_path / "eval.json.episodes.jsonl"
    header, first = map(json.loads, log.read_text().splitlines())
    assert not result.exists() and first["episode"] in (0, 1)
    log.write_text(log.read_text() + '{"episode": 1, "se')  # a line torn by the interruption

    monkeypatch.setattr(LocalPool, "next_result", next_result)
    submitted = []
    submit = LocalPool.submit
    monkeypatch.setattr(LocalPool, "submit", lambda pool, i, seed: (submitted.append(i), submit(pool, i, seed)))
    report = evaluate(EvaluateConfig(out, episodes=2, seed=2, out=result, progress=False))
    assert submitted == [1 - first["episode"]] and report["per_episode"][first["episode"]] == first
    assert not log.exists()

    # another seed set is another evaluation: nothing is taken from a log written for seed 2
    log.write_text(json.dumps(header) + "\n" + json.dumps(first) + "\n")
    submitted.clear()
    evaluate(EvaluateConfig(out, episodes=2, seed=3, out=result, progress=False))
    assert submitted == [0, 1]


def test_evaluating_a_missing_checkpoint_is_one_clear_error(tmp_path, capsys):
    from atg_maniskill.cli import main

    assert main(["evaluate", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1].startswith("error: no checkpoint in")


def test_zero_workers_is_one_clear_error(smoke_checkpoint):
    with pytest.raises(ValueError, match="--workers must be at least 1"):
        evaluate(EvaluateConfig(smoke_checkpoint[0], episodes=1, workers=0, progress=False))


def test_a_corrupted_episode_log_line_is_dropped_and_its_episode_run_again(smoke_checkpoint, tmp_path, caplog):
    out, _ = smoke_checkpoint
    clean = evaluate(EvaluateConfig(out, episodes=3, seed=2, out=tmp_path / "clean.json", progress=False))
    result = tmp_path / "eval.json"
    log = tmp_path / "eval.json.episodes.jsonl"
    header = json.dumps(episode_log_header(EvaluateConfig(out, episodes=3, seed=2, out=result)))
    # episode 0's line corrupted on disk; episode 2's intact; episode 1 never finished
    lines = [header, "\x00\xff not json", json.dumps(clean["per_episode"][2])]
    log.write_text("\n".join(lines) + "\n")
    report = evaluate(EvaluateConfig(out, episodes=3, seed=2, out=result, progress=False))
    assert "dropped 1 damaged line(s); their episodes run again" in caplog.text
    assert report["per_episode"] == clean["per_episode"]


@pytest.mark.slow  # renders every frame: over a minute
def test_videos_film_the_first_episodes_labelled_by_outcome(smoke_checkpoint, tmp_path):
    import imageio.v2 as imageio

    out, _ = smoke_checkpoint
    report = evaluate(EvaluateConfig(out, episodes=3, seed=2, videos=2, out=tmp_path / "eval.json", progress=False))
    folder = tmp_path / "eval-videos"
    for episode in report["per_episode"][:2]:
        outcome = "success" if episode["success_once"] else "failure"
        assert episode["video"] == f"episode_{episode['episode']:03d}_{outcome}.mp4"
        frames = imageio.mimread(folder / episode["video"], format="ffmpeg", memtest=False)
        assert len(frames) == episode["steps"] + 1 and frames[0].shape[-1] == 3 and frames[-1].std() > 5
    assert "video" not in report["per_episode"][2]
    assert sorted(p.name for p in folder.iterdir()) == sorted(e["video"] for e in report["per_episode"][:2])
    plain = evaluate(EvaluateConfig(out, episodes=3, seed=2, out=tmp_path / "plain.json", progress=False))
    strip = [{k: v for k, v in e.items() if k != "video"} for e in report["per_episode"]]
    assert strip == plain["per_episode"]  # filming changes no outcome
