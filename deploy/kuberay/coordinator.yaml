# The morphid coordinator as a Deployment next to the RayCluster. It joins the cluster
# through the head service, keeps its job database on Postgres (several replicas can
# share it), and writes datasets and models to the shared volume.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: morphid-coordinator
spec:
  replicas: 1
  selector:
    matchLabels: {app: morphid-coordinator}
  template:
    metadata:
      labels: {app: morphid-coordinator}
    spec:
      terminationGracePeriodSeconds: 60   # SIGTERM drains requests and stops the dispatcher first
      containers:
        - name: coordinator
          image: morphid:0.1.0
          command: ["morphid", "serve", "--host", "0.0.0.0", "--port", "8000"]
          env:
            - {name: MORPHID_HOME, value: /data/morphid}
            - {name: MORPHID_RAY_ADDRESS, value: "ray://morphid-head-svc:10001"}
            - name: MORPHID_DATABASE_URL
              valueFrom: {secretKeyRef: {name: morphid-db, key: url}}     # postgresql+psycopg://...
            - name: MORPHID_API_TOKEN
              valueFrom: {secretKeyRef: {name: morphid-api, key: token}}
            - {name: RAY_AUTH_MODE, value: token}
            - name: RAY_AUTH_TOKEN
              valueFrom: {secretKeyRef: {name: morphid-ray-auth, key: auth_token}}
          ports:
            - {containerPort: 8000, name: http}
          # /healthz answers on the event loop (renders, shards and identify run in Ray), so a
          # 5 s timeout is headroom, not a guess; three misses in a row are needed to act.
          startupProbe:                  # start-up migrates the database and joins Ray
            httpGet: {path: /healthz, port: http}
            periodSeconds: 5
            timeoutSeconds: 5
            failureThreshold: 36         # 3 minutes
          readinessProbe:
            httpGet: {path: /readyz, port: http}   # reads the database: a slow Postgres takes it out of the Service, not the pod down
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 20
            timeoutSeconds: 5
            failureThreshold: 3
          volumeMounts:
            - {name: morphid-data, mountPath: /data/morphid}
      volumes:
        - name: morphid-data
          persistentVolumeClaim: {claimName: morphid-data}
---
apiVersion: v1
kind: Service
metadata:
  name: morphid-coordinator
spec:
  selector: {app: morphid-coordinator}
  ports:
    - {port: 80, targetPort: http, name: http}
