# The deployed topology: PostgreSQL, a Ray cluster (head + scalable workers),
# one or more runners (Ray drivers) and the API with the dashboard.
#   docker compose up --build --scale ray-worker=4 --scale runner=2
# The same processes are started by hand in tests/test_topology.py.
x-stepstone: &stepstone
  build: .
  image: stepstone:latest
  environment:
    DATABASE_URL: postgresql://stepstone:stepstone@postgres:5432/stepstone
    RAY_ADDRESS: ray-head:6379
    STEPSTONE_EVALUATOR: ray
  restart: unless-stopped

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
      interval: 2s
      retries: 30

  ray-head:
    <<: *stepstone
    command: ray start --head --port=6379 --num-cpus=0 --disable-usage-stats --block
    shm_size: 2gb

  ray-worker:
    <<: *stepstone
    command: ray start --address=ray-head:6379 --disable-usage-stats --block
    shm_size: 2gb
    depends_on: [ray-head]
    deploy:
      replicas: 2

  runner:
    <<: *stepstone
    command: stepstone runner
    depends_on:
      postgres: {condition: service_healthy}
      ray-head: {condition: service_started}

  api:
    <<: *stepstone
    command: stepstone serve --host 0.0.0.0 --port 8000 --no-runner
    ports: ["8000:8000"]
    depends_on:
      postgres: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/ready')"]
      interval: 5s

volumes:
  pgdata:
