"""Tracker training: vectorised environment on the bridge core, PPO, cluster-and-distill.

Every process here runs one thread of numpy's BLAS (set before numpy loads, unless the caller set it): runs
parallelise by processes and physics threads, and OpenBLAS's own threads, spinning beside them, made the learned
velocity estimate's batch matrix products 6x slower (25 against 4 ms for 192 robots) and halved PPO collection.
"""
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
