# The octarm_app browser app in a container:
#   docker build -t octarm . && docker run -p 8080:8080 -p 8081:8081 octarm
# then open http://localhost:8080/ (downloads are served on 8081: map it to the same port).
#
# Numba compiles the kernels once, at build time, into NUMBA_CACHE_DIR, so the
# container starts in seconds. The cache is for the build machine's CPU; to run
# the image on other machines, build it for a generic x86-64 CPU (a little slower):
#   docker build --build-arg NUMBA_CPU_NAME=generic -t octarm .
FROM python:3.11-slim

ARG NUMBA_CPU_NAME=""
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_ROOT_USER_ACTION=ignore \
    NUMBA_CPU_NAME=${NUMBA_CPU_NAME} \
    NUMBA_CACHE_DIR=/home/octarm/.cache/numba

# An unprivileged user that runs the app and owns the Numba cache.
RUN useradd --create-home --uid 10001 --user-group --shell /usr/sbin/nologin octarm

# Install the project (a regular, non-editable install), then drop the sources.
COPY . /tmp/octarm_app-src
RUN pip install /tmp/octarm_app-src && rm -rf /tmp/octarm_app-src

USER octarm
WORKDIR /home/octarm

# Warm the Numba cache as the user that runs the app: the live app's kernels,
# then the command-line paths (RK4 and adaptive runs, the model checks).
RUN python -c "from octarm_app.live.engine import warm_up; warm_up()" \
 && octarm-app check octarm_interactive --t-end 0.2 --no-progress \
 && octarm-app check paper_step_extension --t-end 0.2 --method adaptive --no-progress \
 && octarm-app presets

EXPOSE 8080 8081

# 0.0.0.0 inside the container, so that `docker run -p 8080:8080 -p 8081:8081` reaches it.
CMD ["octarm-app", "--host", "0.0.0.0", "--port", "8080", "--download-port", "8081"]
