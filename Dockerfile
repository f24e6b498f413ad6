# One image for every Stepstone service: api, runner, ray-head, ray-worker (docker-compose.yml).
FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /app

# Mesa's EGL and software GL: MuJoCo's offscreen renderer (the API's /video, stepstone render)
RUN apt-get update \
    && apt-get install -y --no-install-recommends libegl1 libegl-mesa0 libgl1-mesa-dri \
    && rm -rf /var/lib/apt/lists/*
ENV MUJOCO_GL=egl

# The dependencies first, from the pins in pyproject.toml alone: this layer (~900 MB) is built
# again only when pyproject.toml changes, not when the sources do.
COPY pyproject.toml ./
RUN python -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" \
        > /tmp/requirements.txt \
    && pip install -r /tmp/requirements.txt \
    && rm /tmp/requirements.txt

# Then the sources, installed without dependencies (seconds). setup.py ships the dashboard, the
# example paths and the migrations inside the package (tests/test_packaging.py serves from a wheel).
COPY setup.py README.md ./
COPY workers ./workers
COPY backend ./backend
COPY frontend ./frontend
COPY docs/reproduction ./docs/reproduction
COPY scripts ./scripts
RUN pip install --no-deps . && rm -rf build *.egg-info

# numba compiles the controller kernel at build time for every character, not at each container start
RUN python -c "from stepstone import simulation; from stepstone.characters import character_names; \
[simulation.walk_flat(character_name=c, steps=2) for c in character_names()]"

EXPOSE 8000
# The API on every interface of the container needs STEPSTONE_API_TOKEN (`serve` refuses without one).
CMD ["stepstone", "serve", "--host", "0.0.0.0", "--port", "8000", "--no-runner"]
