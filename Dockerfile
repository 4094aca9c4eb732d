# One image for every arena process: tracker, agent, evaluation service, virtual robot (see docker-compose.yml).
#   docker build -t arena:0.1.0 .
# PyTorch from the default index is the CUDA build on Linux (several GB). For the CPU-only wheel, set
# TORCH_INDEX_URL to the PyTorch CPU wheel index (PyTorch's installation page names it):
#   docker build --build-arg TORCH_INDEX_URL=<the CPU wheel index> -t arena:0.1.0 .
# or put TORCH_INDEX_URL=... into a Compose .env file (docker-compose.yml passes it on). Empty: the default index.
FROM python:3.11-slim

ARG TORCH_INDEX_URL=""
ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    OMP_NUM_THREADS=1 \
    MKL_NUM_THREADS=1
WORKDIR /opt/arena

# Torch first, in its own layer: it is by far the largest download and changes least often.
RUN pip install "torch==2.13.0" ${TORCH_INDEX_URL:+--index-url "$TORCH_INDEX_URL"}

COPY pyproject.toml README.md ./
COPY arena arena
COPY domain domain
COPY wire wire
COPY sim sim
COPY agent agent
COPY tracker tracker
COPY evaluation evaluation
COPY web web
RUN pip install . && arena --version

# /data: the evaluation service's SQLite file and token; /camera: the camera model the tracker reads.
# Named volumes mounted there start with this ownership, so the unprivileged user can write them.
RUN useradd --create-home --uid 1000 arena && mkdir -p /data /camera && chown arena:arena /data /camera
USER arena
ENTRYPOINT ["arena"]
CMD ["--help"]
