# The study server: slim Python, the GL libraries headless MuJoCo needs, a non-root user,
# migrations on start, uvicorn. (Not built in the development sandbox: no Docker engine there.)
FROM python:3.11-slim

RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libegl1 libgl1-mesa-dri libosmesa6 fonts-dejavu-core \
 && rm -rf /var/lib/apt/lists/*

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 MUJOCO_GL=egl \
    IMPLIED_VAR_DIR=/data IMPLIED_DATABASE_URL=sqlite:////data/implied.sqlite

WORKDIR /srv/implied
COPY pyproject.toml README.md alembic.ini ./
COPY app ./app
COPY migrations ./migrations
COPY studies ./studies
COPY static ./static
# editable: the app finds alembic.ini, migrations/, studies/ and static/ beside app/
RUN pip install --no-cache-dir -e .
# compile the learner's numba kernel into app/learning/__pycache__ now (readable by the server user)
RUN python -c "from app.learning import ascent; ascent.warm()"

RUN useradd --create-home --uid 10001 implied && mkdir -p /data && chown implied /data
USER implied
VOLUME /data
EXPOSE 8000

# IMPLIED_DATABASE_URL=postgresql+psycopg://... for deployments; IMPLIED_STUDIES='["studies/study_b.toml"]'
CMD ["sh", "-c", "implied migrate && exec uvicorn --factory app.main:create_app --host 0.0.0.0 --port 8000 --no-access-log"]
