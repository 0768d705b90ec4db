# KubeRay RayCluster for morphid: one head, autoscaling CPU workers, a shared volume
# (ReadWriteMany) mounted at /data/morphid on every pod, token authentication on.
apiVersion: ray.io/v1
kind: RayCluster
metadata:
  name: morphid
spec:
  rayVersion: "2.61.0"
  enableInTreeAutoscaling: true
  authOptions:
    mode: token
  headGroupSpec:
    rayStartParams:
      num-cpus: "0"              # schedule no rollouts on the head
    template:
      spec:
        containers:
          - name: ray-head
            image: morphid:0.1.0
            resources:
              requests: {cpu: "1", memory: 4Gi}
              limits: {cpu: "2", memory: 4Gi}
            ports:
              - {containerPort: 6379, name: gcs}
              - {containerPort: 10001, name: client}
            volumeMounts:
              - {name: morphid-data, mountPath: /data/morphid}
        volumes:
          - name: morphid-data
            persistentVolumeClaim: {claimName: morphid-data}
  workerGroupSpecs:
    - groupName: cpu
      replicas: 2
      minReplicas: 1
      maxReplicas: 20
      rayStartParams: {}
      template:
        spec:
          containers:
            - name: ray-worker
              image: morphid:0.1.0
              resources:
                requests: {cpu: "8", memory: 8Gi}
                limits: {cpu: "8", memory: 8Gi}
              volumeMounts:
                - {name: morphid-data, mountPath: /data/morphid}
          volumes:
            - name: morphid-data
              persistentVolumeClaim: {claimName: morphid-data}
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: morphid-data
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 200Gi
