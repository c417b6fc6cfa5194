# KubeRay RayJob: the paper-scale study on Kubernetes (checked by tests/test_cluster_recipes.py).
#   docker build -f cluster/Dockerfile -t YOUR-REGISTRY/rayso:0.1.0 . && docker push YOUR-REGISTRY/rayso:0.1.0
#   kubectl apply -f cluster/rayjob.yaml
#   kubectl logs -f job/rayso-paper                         # the sweep's console (the submitter)
#   kubectl port-forward svc/rayso-paper-head-svc 8265:8265  # dashboard: http://127.0.0.1:8265
#     the token: KubeRay (v1.5.1 or newer, for `authOptions`) keeps it in a Secret it creates for
#     the cluster, data key `auth_token` (`kubectl get secrets | grep rayso-paper`)
#
# Fill in: YOUR-REGISTRY, YOUR-BUCKET (Tune's experiments, written through the `rayso` service
# account: IRSA on EKS, Workload Identity on GKE with gs:// instead), and a ReadWriteMany
# PersistentVolumeClaim `rayso-shared` (EFS, Filestore, NFS) mounted at /data on every pod: the
# sweep runs from /data/rayso, so the Tier I checkpoint (checkpoints/paper/tier1) and
# results/paper/ are on a path every node reads.
#
# Sizing (profile `paper`): 44 Tier II trials of one CPU each (30,000 training games + 1,000
# held-out games per trial) after one Tier I run (30,000 games, one CPU). Up to 3 worker pods of
# 16 CPUs (48 CPUs) run all 44 trials at once; the head runs no trials (num-cpus 0) and holds the
# driver, the Figs 3-4 evaluation and the report. Expect Tier I ~1 h, the grids a few hours.
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: rayso-paper
spec:
  entrypoint: >-
    mkdir -p /data/rayso && cd /data/rayso &&
    rayso sweep --profile paper --storage-path s3://YOUR-BUCKET/rayso/sweep --max-concurrent-trials 0
  shutdownAfterJobFinishes: true     # delete the RayCluster when the sweep ends ...
  ttlSecondsAfterFinished: 3600      # ... an hour later (time to look at the dashboard)
  activeDeadlineSeconds: 86400       # give up after a day
  backoffLimit: 0                    # a rerun resumes; start it yourself after a look at the log
  rayClusterSpec:
    rayVersion: "2.60.1"
    enableInTreeAutoscaling: true    # worker pods come and go with the trials queued
    authOptions:
      mode: token                    # token authentication; KubeRay sets RAY_AUTH_MODE/RAY_AUTH_TOKEN
    headGroupSpec:
      rayStartParams:
        num-cpus: "0"                # no trials on the head
        dashboard-host: "0.0.0.0"    # the submitter reaches it inside the cluster (behind the token)
      template:
        spec:
          serviceAccountName: rayso
          containers:
            - name: ray-head
              image: YOUR-REGISTRY/rayso:0.1.0
              resources:
                requests: {cpu: "4", memory: 16Gi}
                limits: {cpu: "4", memory: 16Gi}
              ports:
                - {containerPort: 6379, name: gcs-server}
                - {containerPort: 8265, name: dashboard}
                - {containerPort: 10001, name: client}
              volumeMounts:
                - {name: shared, mountPath: /data}
          volumes:
            - name: shared
              persistentVolumeClaim: {claimName: rayso-shared}
    workerGroupSpecs:
      - groupName: trials
        replicas: 1                  # Tier I trains on it while the grids wait
        minReplicas: 1
        maxReplicas: 3
        rayStartParams:
          num-cpus: "16"             # one trial per CPU
        template:
          spec:
            serviceAccountName: rayso
            containers:
              - name: ray-worker
                image: YOUR-REGISTRY/rayso:0.1.0
                resources:
                  requests: {cpu: "16", memory: 64Gi}   # about 4 GiB per trial
                  limits: {cpu: "16", memory: 64Gi}
                volumeMounts:
                  - {name: shared, mountPath: /data}
            volumes:
              - name: shared
                persistentVolumeClaim: {claimName: rayso-shared}
