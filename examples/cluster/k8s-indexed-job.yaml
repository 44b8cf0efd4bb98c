# A Kubernetes Indexed Job that runs one drive over 16 shards into a shared volume; run
# examples/cluster/merge.sh (e.g. as a second Job) once it has completed. Each pod's
# JOB_COMPLETION_INDEX (set by Kubernetes for Indexed Jobs) is its dlf-batch --shard; a pod
# that is retried skips the frames it had finished (outputs are written atomically).
# The image is any Debian 12 image with the project installed under /opt/deeplidarflow
# (cmake --install build --prefix /opt/deeplidarflow) and the drive on the volume.
apiVersion: batch/v1
kind: Job
metadata:
  name: dlf-drive-0005
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: dlf-batch
          image: registry.example.org/deeplidarflow:0.1.0
          command: ["/bin/sh", "-c"]
          args:
            - >-
              /opt/deeplidarflow/bin/dlf-batch
              --kitti_raw /data/kitti_raw/2011_09_26/2011_09_26_drive_0005_sync
              --out /data/results/2011_09_26_drive_0005
              --methods conventional,conventional_refined
              --shard "$JOB_COMPLETION_INDEX" --num_shards 16
              --threads 4 --progress=false
          resources:
            requests: {cpu: "4", memory: 8Gi}
            limits: {memory: 8Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: kitti-shared}
