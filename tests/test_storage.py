"""The storage rules (storage.py's docstring), on SQLite and on PostgreSQL alike."""

import threading
import time

import pytest

from stepstone.runspec import ExperimentSpec, RunSpec
from stepstone_service.storage import Conflict, NotFound, Storage


def _job(storage, **kw):
    args = {"task": "HILL", "method": "STOC2", "budget": 100, "seed": 1, "options": {"batch_size": 8}}
    args.update(kw)
    return storage.create_job(RunSpec(**args))


def _point(seq, gamma=0.0):
    return {"seq": seq, "gamma": gamma, "theta": {"a": 1.0}, "f": 0.5, "terms": {"g": 0.5}, "evaluations": seq,
            "simulations": seq, "wall_s": 0.1, "kind": "advance"}


def test_jobs_are_created_read_and_listed(storage):
    a = _job(storage)
    b = _job(storage, task="STEPUP", method="GRAD")
    assert storage.get_job(a.id).state == "queued" and storage.get_job(a.id).spec == RunSpec(
        task="HILL", method="STOC2", budget=100, seed=1, options={"batch_size": 8})
    jobs, total = storage.list_jobs()
    assert total == 2 and [j.id for j in jobs] == [b.id, a.id]
    assert [j.id for j in storage.list_jobs(task="STEPUP")[0]] == [b.id]
    assert [j.id for j in storage.list_jobs(method="STOC2", state="queued")[0]] == [a.id]
    page, total = storage.list_jobs(limit=1, offset=1)
    assert total == 2 and [j.id for j in page] == [a.id]
    with pytest.raises(NotFound):
        storage.get_job(999)


def test_experiments_create_their_jobs(storage):
    exp = storage.create_experiment(ExperimentSpec(task="HILL", methods=["GRAD", "HYBRID", "STOC2"], budget=50,
                                                    seed=2))
    assert len(exp.job_ids) == 3
    again = storage.get_experiment(exp.id)
    assert again.job_ids == exp.job_ids
    assert {storage.get_job(i).method for i in exp.job_ids} == {"GRAD", "HYBRID", "STOC2"}
    assert storage.list_experiments()[1] == 1


def test_claims_are_atomic_under_contention(storage):
    ids = {_job(storage).id for _ in range(6)}
    claimed: list[int] = []
    lock = threading.Lock()

    def worker(n):
        while True:
            got = storage.claim_job(f"runner-{n}", lease_s=30)
            if got is None:
                return
            with lock:
                claimed.append(got[0].id)

    threads = [threading.Thread(target=worker, args=(n,)) for n in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(claimed) == sorted(ids)  # every job once, none twice


def test_a_stale_lease_is_taken_over_and_the_old_owner_is_fenced_off(storage):
    job = _job(storage)
    got, _ = storage.claim_job("old", lease_s=1.0)  # long enough to be fresh on a loaded machine
    assert got.id == job.id and got.lease_owner == "old" and got.attempts == 1
    assert storage.claim_job("new", lease_s=30) is None  # the lease is still fresh
    time.sleep(1.1)
    got, _ = storage.claim_job("new", lease_s=30)
    assert got.id == job.id and got.attempts == 2
    assert not storage.record_step(job.id, "old", points=[_point(0)], progress={}, checkpoint={}, lease_s=30)
    assert storage.renew_leases("old", [job.id], lease_s=30) == set()
    assert storage.renew_leases("new", [job.id], lease_s=30) == {job.id}
    assert not storage.finish_job(job.id, "old", state="finished")
    assert storage.finish_job(job.id, "new", state="finished", stop_reason="reached target")
    assert storage.get_job(job.id).state == "finished"


def test_a_step_stores_points_progress_and_checkpoint_together(storage):
    job = _job(storage)
    storage.claim_job("r", lease_s=30)
    assert storage.record_step(job.id, "r", points=[_point(0), _point(1, 0.5)],
                               progress={"gamma_reached": 0.5, "evaluations": 9}, checkpoint={"step": 1}, lease_s=30)
    # a retried write of the same points stores nothing twice
    assert storage.record_step(job.id, "r", points=[_point(1, 0.5), _point(2, 0.7)],
                               progress={"gamma_reached": 0.7}, checkpoint={"step": 2}, lease_s=30)
    rec = storage.get_job(job.id)
    assert rec.points_count == 3 and rec.gamma_reached == 0.7 and rec.evaluations == 9
    assert storage.get_checkpoint(job.id) == {"step": 2}
    assert [p.seq for p in storage.points(job.id)] == [0, 1, 2]
    assert [p.seq for p in storage.points(job.id, after=0)] == [1, 2]


def test_a_job_keeps_the_model_its_first_runner_recorded_and_resumes_only_under_it(storage):
    """The model (`tasks.model_stamp`) is recorded with the first step, read back exactly (its
    floats too, on both databases), never overwritten by a later step, and a job recorded under
    another controller is refused a resume."""
    from stepstone import tasks

    job = _job(storage, budget=10)
    assert job.model is None  # not run yet
    now = tasks.model_stamp("HILL")
    storage.claim_job("r", lease_s=30)
    assert storage.record_step(job.id, "r", points=[_point(0)], progress={"evaluations": 10}, checkpoint={},
                               lease_s=30, model=now)
    other = {**now, "controller": {**now["controller"], "revision": now["controller"]["revision"] + 1}}
    assert storage.record_step(job.id, "r", points=[_point(1)], progress={}, checkpoint={}, lease_s=30, model=other)
    assert storage.get_job(job.id).model == now and tasks.model_mismatch(storage.get_job(job.id).model, "HILL") is None
    storage.finish_job(job.id, "r", state="finished", stop_reason="budget spent")
    assert storage.resume_job(job.id, budget=20).state == "queued"  # its own model: resumes

    stale = _job(storage, budget=10)
    assert [storage.claim_job("r2", lease_s=30)[0].id for _ in range(2)] == [job.id, stale.id]  # oldest first
    storage.record_step(stale.id, "r2", points=[_point(0)], progress={"evaluations": 10}, checkpoint={}, lease_s=30,
                        model=other)
    storage.finish_job(stale.id, "r2", state="finished", stop_reason="budget spent")
    with pytest.raises(Conflict, match="does not resume here: .*another controller"):
        storage.resume_job(stale.id, budget=20)
    assert storage.get_job(stale.id).state == "finished"  # nothing changed


def test_event_ids_only_grow_and_resume_after_an_id(storage):
    job = _job(storage)
    storage.claim_job("r", lease_s=30)
    storage.record_step(job.id, "r", points=[_point(0)], progress={}, checkpoint={}, lease_s=30)
    storage.finish_job(job.id, "r", state="finished", stop_reason="budget spent")
    events = storage.events(job_id=job.id)
    ids = [e.id for e in events]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)
    assert [e.type for e in events] == ["state", "state", "point", "state"]
    assert [e.id for e in storage.events(job_id=job.id, after=ids[1])] == ids[2:]
    assert events[-1].data["job"]["state"] == "finished"


def test_cancel_and_resume(storage):
    queued = _job(storage)
    assert storage.request_cancel(queued.id).state == "cancelled"
    running = _job(storage)
    storage.claim_job("r", lease_s=30)
    rec = storage.request_cancel(running.id)
    assert rec.state == "running" and rec.cancel_requested and storage.is_cancel_requested(running.id)
    storage.finish_job(running.id, "r", state="cancelled", stop_reason="cancelled")
    with pytest.raises(Conflict):
        storage.request_cancel(running.id)
    resumed = storage.resume_job(running.id)
    assert resumed.state == "queued" and not resumed.cancel_requested
    with pytest.raises(Conflict):
        storage.resume_job(running.id)  # already queued


def test_resume_with_a_larger_budget(storage):
    job = _job(storage, budget=10)
    storage.claim_job("r", lease_s=30)
    storage.record_step(job.id, "r", points=[], progress={"evaluations": 10}, checkpoint={}, lease_s=30)
    storage.finish_job(job.id, "r", state="finished", stop_reason="budget spent")
    with pytest.raises(Conflict):
        storage.resume_job(job.id, budget=5)
    assert storage.resume_job(job.id, budget=40).budget == 40


def test_many_writers_never_see_database_is_locked(storage):
    jobs = [_job(storage) for _ in range(4)]
    for j in jobs:
        storage.claim_job(f"r{j.id}", lease_s=60)
    errors = []

    def writer(job):
        try:
            for seq in range(25):
                assert storage.record_step(job.id, f"r{job.id}", points=[_point(seq)], progress={"evaluations": seq},
                                           checkpoint={"seq": seq}, lease_s=60)
                storage.list_jobs()
        except Exception as err:  # noqa: BLE001 - collected for the assertion
            errors.append(err)

    def creator():
        try:
            for _ in range(20):
                _job(storage)
        except Exception as err:  # noqa: BLE001
            errors.append(err)

    threads = [threading.Thread(target=writer, args=(j,)) for j in jobs] + [threading.Thread(target=creator)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert all(storage.get_job(j.id).points_count == 25 for j in jobs)


def test_a_second_process_sees_the_same_data(database_url):
    a = Storage(database_url)
    job = _job(a)
    b = Storage(database_url)
    assert b.get_job(job.id).task == "HILL"
    a.close()
    b.close()
