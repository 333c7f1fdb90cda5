"""The worker process settings (:mod:`kfcore.mapping.worker_tuning`): malloc unfrozen where a
Dask nanny froze it, left alone elsewhere."""

import os
import subprocess
import sys

import pytest

from kfcore.mapping import make_executor
from kfcore.mapping.worker_tuning import FREEZING_VARIABLES

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

_PROBE = ("from kfcore.mapping.worker_tuning import tune_worker_process, malloc_tuned; "
          "tune_worker_process(); tune_worker_process(); print(malloc_tuned())")


def _probe(extra_env: dict) -> str:
    env = {k: v for k, v in os.environ.items() if k not in FREEZING_VARIABLES}
    env.update(extra_env)
    done = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                          cwd=REPO, env=env, check=True)
    return done.stdout.strip()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="mallopt is glibc's")
def test_a_frozen_threshold_is_unfrozen():
    assert _probe({"MALLOC_TRIM_THRESHOLD_": "65536"}) == "True"


def test_a_process_with_malloc_as_glibc_starts_it_is_left_alone():
    assert _probe({}) == "False"


def _tuned_here(_shared, _item):
    from kfcore.mapping.worker_tuning import malloc_tuned
    return malloc_tuned(), "MALLOC_TRIM_THRESHOLD_" in os.environ


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="mallopt is glibc's")
def test_tasks_on_a_dask_worker_run_with_malloc_unfrozen(cluster):
    with make_executor(scheduler=cluster.scheduler_address) as ex:
        seen = list(ex.map(_tuned_here, range(4)))
    # the nanny froze the threshold in every worker, and the task wrapper unfroze it
    assert seen == [(True, True)] * 4
