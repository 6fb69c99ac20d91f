"""The command line runs BLAS on one thread (integration.blas_threads): same results, the user's setting wins."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

threadpoolctl = pytest.importorskip("threadpoolctl")

from knowledge.rotation.classifier import RotationClassifier  # noqa: E402

_REPORT = ("import json, threadpoolctl; print(json.dumps([i['num_threads'] for i in "
           "threadpoolctl.threadpool_info() if i['user_api'] == 'blas']))")


def _run(code: str, **env: str) -> list[int]:
    e = {k: v for k, v in os.environ.items() if k not in
         ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS", "OMP_NUM_THREADS")}
    e.update(env)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=e,
                         check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_the_limit_holds_for_a_blas_loaded_before_and_after():
    before = ("import numpy\nfrom integration.blas_threads import limit_blas_threads\n"
              "assert limit_blas_threads(1) == 1\n" + _REPORT)
    after = ("from integration.blas_threads import limit_blas_threads\n"
             "assert limit_blas_threads(1) == 1\nimport numpy\n" + _REPORT)
    assert set(_run(before)) == {1}
    assert set(_run(after)) == {1}


def test_a_setting_in_the_environment_wins():
    code = ("import numpy\nfrom integration.blas_threads import limit_blas_threads\n"
            "assert limit_blas_threads(1) is None\n" + _REPORT)
    assert set(_run(code, OPENBLAS_NUM_THREADS="2")) == {2}


def test_the_console_entry_limits_blas_threads():
    code = ("import sys\nfrom integration import cli\ncli.main = lambda: 0\n"
            "assert cli.console_main() == 0\n" + _REPORT)
    assert set(_run(code)) == {1}


def test_rotation_symbols_and_products_do_not_depend_on_the_thread_count():
    model = RotationClassifier.load_packaged("default")
    rng = np.random.default_rng(3)
    w = model.train_windows_
    queries = np.concatenate([rng.random((3000, 3)) * w.max(axis=0),
                              w[rng.integers(0, len(w), 1000)]])
    seqs = np.array_split(queries, 11)
    q = model._queries(queries)
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        many, product = model._symbols_many(seqs), q @ model._w_aug
        brute = np.concatenate([model._symbols(s) for s in seqs])
    with threadpoolctl.threadpool_limits(limits=1, user_api="blas"):
        np.testing.assert_array_equal(model._symbols_many(seqs), many)
        np.testing.assert_array_equal(np.concatenate([model._symbols(s) for s in seqs]), brute)
        np.testing.assert_array_equal(q @ model._w_aug, product)


def test_a_bad_thread_count_is_refused():
    from integration.blas_threads import limit_blas_threads

    with pytest.raises(ValueError, match="n >= 1"):
        limit_blas_threads(0)
