# The deployed topology: PostgreSQL, a Ray cluster (a head with no CPUs, scalable workers that
# declare theirs), a runner (a Ray driver on a CPU-less node of its own) and the API with the
# dashboard, from one image (Dockerfile).
#
#   export STEPSTONE_API_TOKEN=$(openssl rand -hex 32) RAY_AUTH_TOKEN=$(openssl rand -hex 32)
#   docker compose up --build --scale ray-worker=4
#
# The runner's evaluator follows the cluster: a worker scaled in later gets actors, one that
# leaves has its chunks handed to the others. The API is published on 127.0.0.1:8000; to
# publish it wider set STEPSTONE_API_BIND=0.0.0.0 (and STEPSTONE_ALLOWED_HOSTS to the name
# clients use); state-changing requests always need the token. tests/test_topology.py runs
# these services' commands and environments as processes.
x-stepstone: &stepstone
  build: .
  image: stepstone:latest
  init: true  # PID 1 reaps Ray's children and forwards signals
  restart: unless-stopped

x-ray-env: &ray-env
  RAY_ADDRESS: ray-head:6379
  RAY_AUTH_MODE: token  # every Ray process checks the cluster's shared secret
  RAY_AUTH_TOKEN: ${RAY_AUTH_TOKEN:?set RAY_AUTH_TOKEN, the Ray cluster's shared secret}
  RAY_USAGE_STATS_ENABLED: "0"

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: stepstone
      POSTGRES_PASSWORD: stepstone
      POSTGRES_DB: stepstone
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "stepstone"]
      interval: 5s
      timeout: 5s
      retries: 5
      start_period: 20s
    restart: unless-stopped

  ray-head:
    <<: *stepstone
    command: ["ray", "start", "--head", "--port=6379", "--num-cpus=0", "--include-dashboard=false",
              "--disable-usage-stats", "--block"]
    environment:
      <<: *ray-env
    shm_size: 1gb
    healthcheck:
      test: ["CMD", "ray", "health-check", "--address", "127.0.0.1:6379"]
      interval: 10s
      timeout: 10s
      retries: 3
      start_period: 30s

  ray-worker:
    <<: *stepstone
    # the CPUs it offers Ray: the same number as its limit, so Ray never places more actors than it runs
    command: ["ray", "start", "--address=ray-head:6379", "--num-cpus=${RAY_WORKER_CPUS:-2}",
              "--disable-usage-stats", "--block"]
    environment:
      <<: *ray-env
    shm_size: 2gb
    deploy:
      replicas: 2
      resources:
        limits:
          cpus: "${RAY_WORKER_CPUS:-2}"
    depends_on:
      ray-head: {condition: service_healthy}
    healthcheck:  # `ray start --block` exits when its raylet dies; this checks it still reaches the head
      test: ["CMD", "ray", "health-check", "--address", "ray-head:6379"]
      interval: 10s
      timeout: 10s
      retries: 3
      start_period: 30s

  runner:
    <<: *stepstone
    command: ["sh", "scripts/ray-driver.sh", "stepstone", "runner"]
    environment:
      <<: *ray-env
      DATABASE_URL: postgresql://stepstone:stepstone@postgres:5432/stepstone
      STEPSTONE_EVALUATOR: ray
    shm_size: 1gb
    depends_on:
      postgres: {condition: service_healthy}
      ray-head: {condition: service_healthy}

  api:
    <<: *stepstone
    command: ["stepstone", "serve", "--host", "0.0.0.0", "--port", "8000", "--no-runner"]
    environment:
      DATABASE_URL: postgresql://stepstone:stepstone@postgres:5432/stepstone
      STEPSTONE_API_TOKEN: ${STEPSTONE_API_TOKEN:?set STEPSTONE_API_TOKEN; the API refuses to be published without one}
      STEPSTONE_ALLOWED_HOSTS: ${STEPSTONE_ALLOWED_HOSTS:-localhost,127.0.0.1}
    ports: ["${STEPSTONE_API_BIND:-127.0.0.1}:8000:8000"]
    depends_on:
      postgres: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/ready', timeout=4)"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 60s

volumes:
  pgdata:
