# One image for every Stepstone service: api, runner, ray-head, ray-worker.
FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1
WORKDIR /app
COPY pyproject.toml README.md ./
COPY workers ./workers
COPY backend ./backend
COPY frontend ./frontend
RUN pip install --no-cache-dir .
# numba compiles the controller once at build time, not at every container start
RUN python -c "from stepstone import simulation; simulation.walk_flat(steps=2)"
EXPOSE 8000
CMD ["stepstone", "serve", "--host", "0.0.0.0", "--port", "8000", "--no-runner"]
