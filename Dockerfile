# One image for every sar service; compose.yaml picks each service with its `command`.
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /app

# Editable, so the services find the models in /app/hddl beside their code, as in a checkout.
COPY pyproject.toml README.md ./
COPY shared/ shared/
COPY services/ services/
COPY sar/ sar/
COPY hddl/ hddl/
RUN pip install -e . \
    && useradd --system --uid 10001 --home-dir /app sar \
    && mkdir /data \
    && chown sar /data

USER 10001
CMD ["python", "-m", "services.planner"]
