"""The review API through FastAPI's test client: queue order, every decision, undo, two reviewers, safety."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tests.review.conftest import client_for, open_session

pytest.importorskip("fastapi")


def _rule_values(dataset, split, sample_id):
    record = json.loads((dataset / split / sample_id / "trajectory.json").read_text())
    return record["rules"]


def test_queue_puts_doubt_first_closest_first_then_a_round_robin_audit(dataset):
    """The doubt set and its order recomputed here from the files' rule values and the dataset's thresholds."""
    session = open_session(dataset, "doubt.collision_distance_m=1.0", "doubt.acceleration_mps2=0.6")
    thresholds = json.loads((dataset / "metadata.json").read_text())["thresholds"]
    expected = []
    for position, sample_id in enumerate(session.index.ids):
        rules = _rule_values(dataset, session.index.split[position], sample_id)
        lon = rules["longitudinal"]
        checks = [(rules["collision"]["min_distance_m"], thresholds["collision_margin_m"], 1.0),
                  (lon["peak_accel_mps2"], thresholds["max_longitudinal_accel_mps2"], 0.6),
                  (lon["peak_decel_mps2"], thresholds["min_longitudinal_accel_mps2"], 0.6),
                  (rules["drivable"]["max_departure_m"], thresholds["drivable_tolerance_m"], 0.15)]
        if lon["peak_accel_mps2"] > thresholds["max_longitudinal_accel_mps2"]:
            checks.append((lon["accel_over_s"], thresholds["accel_min_duration_s"], 0.15))
        if lon["peak_decel_mps2"] < thresholds["min_longitudinal_accel_mps2"]:
            checks.append((lon["decel_over_s"], thresholds["accel_min_duration_s"], 0.15))
        if rules["line"]["crossed"]:
            checks.append((session.index.horizon_s - rules["line"]["first_cross_time_s"], 0.0, 0.3))
        close = [abs(v - t) / b for v, t, b in checks if v is not None and abs(v - t) <= b]
        if close:
            expected.append((min(close), position))
    expected = [position for _, position in sorted(expected)]
    assert expected, "the fixture should have samples near a threshold"
    order = list(session.queue.order)
    assert order[:len(expected)] == expected
    assert sorted(order) == list(range(len(session.index)))
    # The audit: the first pass takes one sample of each (label, source) stratum before any takes a second.
    audit = order[len(expected):]
    strata = [(session.index.label[p], session.index.source[p]) for p in audit]
    first_pass = strata[:len(set(strata))]
    assert len(set(first_pass)) == len(set(strata))
    session.close()


def test_next_serves_the_queue_in_order_and_each_decision_type(dataset):
    session = open_session(dataset, "double_review_share=0.0")
    client = client_for(session)
    order = [session.index.ids[p] for p in session.queue.order]
    first = client.get("/api/queue/next", params={"reviewer": "alice"}).json()
    assert first["id"] == order[0] and first["progress"]["total"] == len(order)
    sample = client.get(f"/api/samples/{first['id']}").json()
    assert sample["label"] in sample["labels"] and sample["rules"][0]["threshold"] == 0.3
    assert set(sample["images"]) >= {"bev", "front_view"}
    assert client.get(sample["images"]["bev"]).headers["content-type"] == "image/png"

    def post(sample_id, **body):
        return client.post(f"/api/samples/{sample_id}/decisions", json={"reviewer": "alice", **body})

    assert post(order[0], decision="accept", fingerprint=sample["fingerprint"]).status_code == 200
    other = next(label for label in ("no_risk", "collision") if label != session.index.label[session.queue.order[1]])
    assert post(order[1], decision="relabel").status_code == 400            # no label
    assert post(order[1], decision="relabel", label="crash").status_code == 400
    assert post(order[1], decision="relabel", label=other).status_code == 200
    assert post(order[2], decision="reject").status_code == 400             # no reason
    assert post(order[2], decision="reject", reason="picture unreadable").status_code == 200
    assert post(order[3], decision="skip").status_code == 200
    assert post(order[4], decision="accept", caption="#Scene description: x\n#Trajectory analysis: y\n"
                                                     "#Trajectory risk: The risk is no risk.").status_code == 200
    assert post(order[4], decision="maybe").status_code == 400
    assert client.post(f"/api/samples/{order[4]}/decisions", json={"reviewer": "alice", "decision": "accept",
                                                                    "colour": "red"}).status_code == 422
    # Decided and skipped samples are not served again while others are left.
    assert client.get("/api/queue/next", params={"reviewer": "alice"}).json()["id"] == order[5]
    client.get("/api/queue/next", params={"reviewer": "carol"})    # asks, never decides
    stats = client.get("/api/stats").json()
    assert stats["verdicts"] == {"accept": 2, "reject": 1, "relabel": 1}
    assert stats["reviewers"] == ["alice"]                 # who decided, not who only asked for a sample
    assert stats["rejected_by_reason"] == {"picture unreadable": 1}
    assert stats["relabelled"] == {f"{session.index.label[session.queue.order[1]]} -> {other}": 1}
    # Filters: decided samples can be browsed by decision.
    browsed = client.get("/api/queue/next", params={"reviewer": "alice", "decision": "reject"}).json()["id"]
    assert browsed == order[2]
    assert client.get("/api/queue/next", params={"reviewer": "alice", "decision": "reject",
                                                 "after": order[2]}).json()["id"] is None
    label = session.index.label[session.queue.order[6]]
    filtered = client.get("/api/queue/next", params={"reviewer": "alice", "label": label}).json()["id"]
    assert session.index.label[session.state.position[filtered]] == label
    assert client.get("/api/queue/next", params={"reviewer": "alice", "label": "weather"}).status_code == 400
    session.close()


def test_undo_pops_the_latest_decision_and_the_sample_comes_back(dataset):
    session = open_session(dataset, "double_review_share=0.0")
    client = client_for(session)
    first = client.get("/api/queue/next", params={"reviewer": "bob"}).json()["id"]
    client.post(f"/api/samples/{first}/decisions", json={"reviewer": "bob", "decision": "reject", "reason": "dup"})
    second = client.get("/api/queue/next", params={"reviewer": "bob"}).json()["id"]
    assert second != first
    undone = client.post("/api/undo", json={"reviewer": "bob"}).json()
    assert undone["sample_id"] == first
    assert client.get("/api/queue/next", params={"reviewer": "bob"}).json()["id"] == first
    assert client.get("/api/stats").json()["reviewed"] == 0
    assert client.post("/api/undo", json={"reviewer": "bob"}).status_code == 409   # nothing left to undo
    # The log keeps all three events; the undo names what it undid and what the state was.
    history = client.get(f"/api/samples/{first}").json()["history"]
    assert [e["decision"] for e in history] == ["reject", "undo"]
    assert history[1]["undoes"] == history[0]["event_id"] and history[1]["previous"]["decision"] == "reject"
    session.close()
    # Replayed from the log on restart: the same state.
    again = open_session(dataset, "double_review_share=0.0")
    assert again.state.review_count.sum() == 0 and again.next_sample("bob") == first
    again.close()


def test_two_reviewers_get_different_samples_and_double_review_goes_to_a_second(dataset):
    session = open_session(dataset, "double_review_share=1.0")
    client = client_for(session)
    a = client.get("/api/queue/next", params={"reviewer": "ann"}).json()["id"]
    b = client.get("/api/queue/next", params={"reviewer": "ben"}).json()["id"]
    assert a != b                      # ann's sample is claimed for her
    client.post(f"/api/samples/{a}/decisions", json={"reviewer": "ann", "decision": "accept"})
    # Every sample needs two reviewers: each one's sample (the first two of the queue) goes to the other for
    # the second review, and nobody is given a sample they decided.
    client.post(f"/api/samples/{b}/decisions", json={"reviewer": "ben", "decision": "accept"})
    assert client.get("/api/queue/next", params={"reviewer": "ben"}).json()["id"] == a
    assert client.get("/api/queue/next", params={"reviewer": "ann"}).json()["id"] == b
    session.close()


def test_concurrent_decisions_from_two_reviewers_lose_nothing(dataset):
    from concurrent.futures import ThreadPoolExecutor

    session = open_session(dataset, "double_review_share=1.0")
    client = client_for(session)
    ids = session.index.ids

    def decide(args):
        reviewer, sample_id = args
        return client.post(f"/api/samples/{sample_id}/decisions",
                           json={"reviewer": reviewer, "decision": "accept"}).json()["event_id"]

    jobs = [(reviewer, sample_id) for sample_id in ids for reviewer in ("r1", "r2")]
    with ThreadPoolExecutor(8) as pool:
        event_ids = list(pool.map(decide, jobs))
    assert len(set(event_ids)) == len(jobs)
    assert len(session.store.events()) == len(jobs)
    assert (session.state.review_count == 2).all()
    session.close()


def test_kappa_and_confusion_match_scikit_learn(dataset):
    from sklearn.metrics import cohen_kappa_score

    session = open_session(dataset, "double_review_share=1.0")
    labels = ["no_risk", "collision", "abnormal_acceleration", "abnormal_deceleration", "illegal_lane_change"]
    rng = np.random.default_rng(3)
    first, second = [], []
    for position, sample_id in enumerate(session.index.ids):
        machine = session.index.label[position]
        answers = []
        for reviewer in ("r1", "r2"):
            roll = rng.random()
            if roll < 0.6:
                session.decide(sample_id, reviewer=reviewer, decision="accept")
                answers.append(machine)
            elif roll < 0.8:
                session.decide(sample_id, reviewer=reviewer, decision="reject", reason="caption wrong")
                answers.append("rejected")
            else:
                new = labels[int(rng.integers(0, 5))]
                session.decide(sample_id, reviewer=reviewer, decision="relabel" if new != machine else "accept",
                               label=new if new != machine else None)
                answers.append(new)
        first.append(answers[0])
        second.append(answers[1])
    from drivemrp.review.review_stats import review_statistics

    agreement = review_statistics(session)["agreement"]
    assert agreement["pairs"] == len(session.index.ids)
    assert math.isclose(agreement["cohen_kappa"], cohen_kappa_score(first, second), abs_tol=1e-12)
    for a in set(first):
        for b in set(second):
            assert agreement["confusion"][a][b] == sum(x == a and y == b for x, y in zip(first, second))
    session.close()


def test_a_sample_changed_on_disk_or_since_loaded_is_refused(dataset):
    session = open_session(dataset)
    client = client_for(session)
    sample_id = session.index.ids[0]
    sample = client.get(f"/api/samples/{sample_id}").json()
    stale = client.post(f"/api/samples/{sample_id}/decisions",
                        json={"reviewer": "a", "decision": "accept", "fingerprint": "0" * 20})
    assert stale.status_code == 409 and "changed since it was loaded" in stale.json()["detail"]
    caption = dataset / sample["split"] / sample_id / "caption.txt"
    caption.write_text(caption.read_text() + " rebuilt")
    changed = client.post(f"/api/samples/{sample_id}/decisions",
                          json={"reviewer": "a", "decision": "accept", "fingerprint": sample["fingerprint"]})
    assert changed.status_code == 409 and "changed on disk" in changed.json()["detail"]
    assert session.store.events() == []
    session.close()


def test_paths_tokens_content_type_and_origin(dataset):
    session = open_session(dataset)
    client = client_for(session)
    sample_id = session.index.ids[0]
    for path in ("/api/samples/..%2F..%2Fetc", "/api/samples/..%2F..%2Fetc%2Fpasswd",
                 f"/api/samples/{sample_id}/images/..%2F..%2Fmetadata.json",
                 f"/api/samples/{sample_id}/images/trajectory.json", "/api/samples/.hidden",
                 "/static/..%2F..%2Fsession.py", "/static/index.html"):
        response = client.get(path)
        assert response.status_code in (400, 404), path
        assert "root:" not in response.text and "thresholds" not in response.text
    form = client.post(f"/api/samples/{sample_id}/decisions", content="reviewer=a&decision=accept",
                       headers={"Content-Type": "application/x-www-form-urlencoded"})
    assert form.status_code == 415
    cross = client.post(f"/api/samples/{sample_id}/decisions", json={"reviewer": "a", "decision": "accept"},
                        headers={"Origin": "http://evil.example"})
    assert cross.status_code == 403
    same = client.post(f"/api/samples/{sample_id}/decisions", json={"reviewer": "a", "decision": "accept"},
                       headers={"Origin": "http://127.0.0.1:8765"})
    assert same.status_code == 200
    assert client.get("/api/queue/next", params={"reviewer": "no spaces"}).status_code == 400

    guarded = client_for(session, token="s3cret-token-0123456789")
    assert guarded.get("/api/stats").status_code == 401
    assert guarded.get("/api/stats", headers={"Authorization": "Bearer wrong"}).status_code == 401
    assert guarded.get("/api/stats", headers={"Authorization": "Bearer caf\u00e9".encode("latin-1")}).status_code == 401
    assert guarded.get("/api/stats", headers={"Authorization": "Bearer s3cret-token-0123456789"}).status_code == 200
    login = guarded.get("/?token=s3cret-token-0123456789", follow_redirects=False)
    assert login.status_code == 303 and "httponly" in login.headers["set-cookie"].lower()
    assert guarded.get("/api/stats").status_code == 200      # the cookie now travels
    session.close()


def test_dns_rebinding_host_refused_without_a_token(dataset):
    """A page on evil.example whose name is made to resolve to 127.0.0.1 sends Host and Origin both
    evil.example:PORT: "same-origin" to the browser. Without a token only loopback Host names are answered."""
    session = open_session(dataset)
    client = client_for(session)
    sample_id = session.index.ids[0]
    rebound = {"Host": "evil.example:8765", "Origin": "http://evil.example:8765"}
    decided = client.post(f"/api/samples/{sample_id}/decisions", json={"reviewer": "a", "decision": "accept"},
                          headers=rebound)
    assert decided.status_code == 421
    assert client.get("/api/stats", headers={"Host": "evil.example:8765"}).status_code == 421
    assert client.get(f"/api/samples/{sample_id}", headers={"Host": "attacker.test"}).status_code == 421
    assert session.store.events() == []
    for host in ("localhost:8765", "127.0.0.1:8765", "[::1]:8765", "review.localhost:8765"):
        assert client.get("/api/stats", headers={"Host": host}).status_code == 200, host
    bound = client_for(session, served_host="10.1.2.3")
    assert bound.get("/api/stats", headers={"Host": "10.1.2.3:8765"}).status_code == 200
    # With a token the token is the guard (a rebinding page does not have it); any Host name is answered.
    guarded = client_for(session, token="s3cret-token-0123456789")
    assert guarded.get("/api/stats", headers={"Host": "review.example.org",
                                              "Authorization": "Bearer s3cret-token-0123456789"}).status_code == 200
    session.close()
