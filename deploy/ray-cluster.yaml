# Ray cluster launcher config (`ray up deploy/ray-cluster.yaml`): a head node that also runs
# the coordinator, and autoscaled CPU workers. All nodes mount the same shared storage at
# /data/morphid (datasets and models must be reachable from every worker).
cluster_name: morphid
max_workers: 8
idle_timeout_minutes: 10

provider:
  type: aws
  region: us-west-2
  cache_stopped_nodes: false

docker:
  image: morphid:0.1.0            # built from deploy/Dockerfile and pushed to your registry
  container_name: morphid
  pull_before_run: true
  run_options:
    - --ulimit nofile=65536:65536
    - -v /mnt/shared/morphid:/data/morphid   # e.g. an EFS/NFS mount on every node

auth:
  ssh_user: ubuntu

available_node_types:
  head:
    resources: {"CPU": 2}          # keep the head light: the coordinator lives here
    node_config:
      InstanceType: m6i.large
  cpu_worker:
    min_workers: 1
    max_workers: 8
    resources: {}
    node_config:
      InstanceType: c6i.4xlarge    # rollouts are single-core physics: many cores per node

head_node_type: head

setup_commands: []

head_start_ray_commands:
  - ray stop
  - ray start --head --port=6379 --autoscaling-config=~/ray_bootstrap_config.yaml --disable-usage-stats
  - nohup env MORPHID_RAY_ADDRESS=auto MORPHID_HOME=/data/morphid morphid serve --host 0.0.0.0 --port 8000 > /tmp/morphid-serve.log 2>&1 &

worker_start_ray_commands:
  - ray stop
  - ray start --address=$RAY_HEAD_IP:6379 --disable-usage-stats
