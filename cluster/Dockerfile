# The image of cluster/rayjob.yaml: Ray 2.60 on Python 3.11, torch's CPU build, rayso.
#   docker build -f cluster/Dockerfile -t YOUR-REGISTRY/rayso:0.1.0 . && docker push YOUR-REGISTRY/rayso:0.1.0
FROM rayproject/ray:2.60.1-py311-cpu
COPY --chown=ray:users pyproject.toml README.md /home/ray/rayso/
COPY --chown=ray:users rayso /home/ray/rayso/rayso
COPY --chown=ray:users analysis /home/ray/rayso/analysis
COPY --chown=ray:users tune_configs /home/ray/rayso/tune_configs
RUN pip install --no-cache-dir torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu \
 && pip install --no-cache-dir -e /home/ray/rayso
