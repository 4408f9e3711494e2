"""Load mix for ftplan: plans, recoveries and self-motion requests (002 protocol scenarios).

Used by ``benchmarks/load/run.sh``; 503 (saturated, by design) is counted apart, not as an error.
"""

from __future__ import annotations

import json
import random
import time

from locust import HttpUser, between, task

PLANAR = {"preset": "planar3-100"}


def scenario(rng: random.Random) -> dict:
    xs = [rng.uniform(100, 200), 0.0]
    while True:
        d, a = rng.uniform(0, 200), rng.uniform(0, 6.283185307179586)
        g = [xs[0] + d * __import__("math").cos(a), d * __import__("math").sin(a)]
        if (g[0] ** 2 + g[1] ** 2) ** 0.5 <= 300:
            break
    obs = []
    for _ in range(rng.choice([0, 4, 8])):
        r, b = 300 * rng.random() ** 0.5, rng.uniform(0, 6.283185307179586)
        obs.append({"type": "circle", "center": [r * __import__("math").cos(b), r * __import__("math").sin(b)], "radius": 20})
    return {"robot": PLANAR, "start": xs, "goal": g, "obstacles": obs}


# a fixed pool of requests so HTTP and in-process throughput are measured on the same work
RNG = random.Random(7)
PLANS = [scenario(RNG) for _ in range(40)]
RECOVERIES = [{**p, "failure": {"joint": RNG.randrange(3), "at": RNG.random()}} for p in PLANS]
MOTIONS = [{"robot": PLANAR, "target": [RNG.uniform(100, 250), RNG.uniform(-50, 50)]} for _ in range(40)]


class Client(HttpUser):
    wait_time = between(0.0, 0.01)

    def _post(self, path: str, body: dict, name: str) -> None:
        with self.client.post(path, data=json.dumps(body), headers={"content-type": "application/json"},
                              name=name, catch_response=True) as r:
            if r.status_code == 503:
                r.request_meta["name"] = name + " [503]"  # deliberate back-pressure, reported apart
                r.success()
                time.sleep(float(r.headers.get("retry-after", "1")))  # a well-behaved client backs off
            elif r.status_code in (200, 409):  # 409: recovery of a plan that is not guaranteed
                r.success()
            else:
                r.failure(f"status {r.status_code}: {r.text[:200]}")

    @task(4)
    def plan(self) -> None:
        self._post("/v1/plans", random.choice(PLANS), "plan")

    @task(3)
    def recovery(self) -> None:
        self._post("/v1/plans/recovery", random.choice(RECOVERIES), "recovery")

    @task(3)
    def self_motion(self) -> None:
        self._post("/v1/self-motion", random.choice(MOTIONS), "self-motion")
