#!/bin/sh
# Run a Ray driver (`stepstone runner`) in a container that has no Ray node of its own.
#
# A driver joining a cluster by address (ray.init(address="ray-head:6379")) attaches to a
# raylet on its own machine; in a container without one Ray fails to find a local node.
# So the container first joins the cluster as a node that offers no CPUs (no evaluator
# actor is placed here; they go to the ray-worker nodes), then becomes the driver:
#   sh scripts/ray-driver.sh stepstone runner
# The node's processes live and die with the container (its PID 1 is the driver, exec'd).
set -eu
: "${RAY_ADDRESS:?RAY_ADDRESS must name the Ray cluster to join (host:port)}"
ray start --address="$RAY_ADDRESS" --num-cpus=0 --disable-usage-stats
exec "$@"
