# `ray up` recipe for the paper-scale study on AWS (Ray cluster launcher; schema-checked by
# tests/test_cluster_recipes.py). From the repository root:
#
#   ray get-auth-token --generate            # once: the cluster's token (~/.ray/auth_token)
#   ray up cluster/aws.yaml                  # head + 1 worker; the autoscaler adds up to 3
#   ray exec cluster/aws.yaml --tmux \
#     'cd /mnt/efs/rayso && rayso sweep --profile paper --storage-path s3://YOUR-BUCKET/rayso/sweep --max-concurrent-trials 0'
#   ray exec cluster/aws.yaml --tmux \
#     'cd /mnt/efs/rayso && rayso sweep --profile quick_n12 --storage-path s3://YOUR-BUCKET/rayso/sweep --max-concurrent-trials 0 --bundle-size 1'
#                                            # or the N = 12 study (docs/scaling.md)
#   ray exec cluster/aws.yaml --tmux \
#     'cd /mnt/efs/rayso && rayso sweep --profile quick_n24_relational --storage-path s3://YOUR-BUCKET/rayso/sweep --max-concurrent-trials 0 --bundle-size 1'
#                                            # or the scaling design at N = 24, three draws
#   ray dashboard cluster/aws.yaml           # the dashboard on http://127.0.0.1:8265 over SSH
#   ray attach cluster/aws.yaml --tmux       # back to the sweep's console
#   ray rsync-down cluster/aws.yaml /mnt/efs/rayso/results/paper results/   # when it is done
#   ray down cluster/aws.yaml
#
# Fill in: YOUR-BUCKET (Tune's experiments; the nodes' instance profile must write it) and the
# EFS file system (fs-XXXXXXXX, in the same VPC, its security group open to NFS from the nodes).
# The sweep runs from /mnt/efs/rayso, so the Tier I checkpoint (checkpoints/paper/tier1), its
# Tune run and results/paper/ lie on EFS, which every node mounts: trials on any node read the
# same Tier I workers, and the driver reads every trial's checkpoint from S3.
#
# Sizing (design.md §4, profile `paper`): 44 Tier II trials (11 w + 11 cost pairs x 3 seeds), one CPU
# each, 30,000 games + 1,000 held-out games per trial; Tier I first (30,000 games, one trial).
# Three 16-vCPU workers (48 CPUs) run all 44 trials at once; the head runs no trials (0 CPUs)
# and hosts the driver, the Figs 3-4 evaluation and the report. The N = 12 study (profile
# `quick_n12`: twelve workers sharing one module, 12,000 Tier I games, then two grids of 11
# trials of 3,000 games, one grid after the other) runs each grid's 11 trials one setting each
# (`--bundle-size 1`) at once on one of them. The scaling design at N = 24 (`quick_n24_relational`:
# relational set workers and the set manager, three draws; docs/scaling.md's cost per stage): its
# three Tier I draws train at once, one CPU each (about 40-60 min: 12,000 games took 1,860 s on
# two threads at N = 24), then each draw's study runs its grids' 11 settings at once (7-8 min of
# training at the 0.13-0.16 s a game measured in the N = 24 study's draw 1, and about 1 of
# evaluation per setting, ~0.5 GB of replay each), the draws' six grids one after the other, each
# draw's Figs 3-4 evaluation ~6 min: about 2 hours on one worker node, which three draws' Tier I
# and one grid at a time keep busy; more nodes do not shorten it.
cluster_name: rayso-paper

max_workers: 3
upscaling_speed: 1.0
idle_timeout_minutes: 10

docker:
  image: rayproject/ray:2.60.1-py311-cpu   # Python 3.11 and the Ray that pyproject.toml pins
  container_name: rayso
  pull_before_run: true
  run_options:
    - --ulimit nofile=65536:65536
    - -v /mnt/efs:/mnt/efs                # the shared EFS volume, inside the container too

provider:
  type: aws
  region: us-west-2
  availability_zone: us-west-2a
  cache_stopped_nodes: false

auth:
  ssh_user: ubuntu

available_node_types:
  ray.head.default:
    resources: {"CPU": 0}                 # no trials on the head: driver, GCS, dashboard only
    node_config:
      InstanceType: m5.xlarge             # 4 vCPU, 16 GiB
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs: {VolumeSize: 100}
  ray.worker.trials:
    min_workers: 1                        # Tier I trains on it while the grids wait
    max_workers: 3
    resources: {"CPU": 16}                # one Ray CPU per vCPU: 16 trials per node
    node_config:
      InstanceType: m5.4xlarge            # 16 vCPU, 64 GiB (about 4 GiB per trial)
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs: {VolumeSize: 100}

head_node_type: ray.head.default

# The repository (run `ray up` from its root) and the cluster's token, on every node.
file_mounts:
  "~/rayso": "."
  "~/.ray/auth_token": "~/.ray/auth_token"
rsync_exclude: [".venv", "checkpoints", "results", ".git", "__pycache__"]
cluster_synced_files: []
file_mounts_sync_continuously: false

# On the host, before Docker starts: mount EFS (replace fs-XXXXXXXX).
initialization_commands:
  - sudo apt-get update -qq && sudo apt-get install -y -qq nfs-common
  - >-
    sudo mkdir -p /mnt/efs && (mountpoint -q /mnt/efs || sudo mount -t nfs4
    -o nfsvers=4.1,rsize=1048576,wsize=1048576,hard,timeo=600,retrans=2,noresvport
    fs-XXXXXXXX.efs.us-west-2.amazonaws.com:/ /mnt/efs) && sudo chmod 777 /mnt/efs

# In the container, on every node: torch's CPU build, then rayso.
setup_commands:
  - pip install -q torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
  - pip install -q -e ~/rayso
  - mkdir -p /mnt/efs/rayso

head_setup_commands:
  - pip install -q 'boto3>=1.4.8'
worker_setup_commands: []

# Ray 2.60 turns token authentication on when ~/.ray/auth_token exists (mounted above). The
# dashboard listens on loopback: `ray dashboard cluster/aws.yaml` forwards it over SSH.
head_start_ray_commands:
  - ray stop
  - >-
    ulimit -n 65536; ray start --head --port=6379 --object-manager-port=8076
    --autoscaling-config=~/ray_bootstrap_config.yaml --dashboard-host=127.0.0.1
worker_start_ray_commands:
  - ray stop
  - ulimit -n 65536; ray start --address=$RAY_HEAD_IP:6379 --object-manager-port=8076
