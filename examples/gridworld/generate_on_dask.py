"""Generate a PHS dataset over a dask.distributed cluster: the way past one machine.

Any ``concurrent.futures.Executor`` can run dataset generation; a dask client's executor spreads
the shards over a cluster's workers. Here the cluster is local; point ``Client`` at a scheduler
address to use a real one (every worker needs learnheur installed). The result is identical to a
single-process run with the same seed, whatever the number of workers.

    pip install "learnheur[dask]"
    python examples/gridworld/generate_on_dask.py --out runs/phs-dask
"""

import argparse

from dask.distributed import Client, LocalCluster

import learnheur
from learnheur.data import generate, load_dataset
from learnheur.explore import BackwardPHS

parser = argparse.ArgumentParser()
parser.add_argument("--out", default="runs/phs-dask")
parser.add_argument("--scenarios", type=int, default=531)
parser.add_argument("--workers", type=int, default=2)
args = parser.parse_args()

if __name__ == "__main__":
    domain = learnheur.make("GridWorld-v0")
    with (
        LocalCluster(n_workers=args.workers, threads_per_worker=1, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        generate(
            domain,
            BackwardPHS(k_expl=4.25),
            scenarios=args.scenarios,
            seed=1,
            out=args.out,
            executor=client.get_executor(),
        )
    print(load_dataset(args.out).summary())
