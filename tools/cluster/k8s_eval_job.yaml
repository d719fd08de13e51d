# A Kubernetes Indexed Job of gsnav evaluation shards: completion index i of n runs
# `gsnav eval --shard i/n` into a shared volume; merge afterwards with `gsnav eval-merge`
# (docs/cluster.md). Set the image, the dataset path and the volume for your cluster.
apiVersion: batch/v1
kind: Job
metadata:
  name: gsnav-eval
spec:
  completions: 16
  parallelism: 16
  completionMode: Indexed
  backoffLimit: 32
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: gsnav
          image: registry.example.org/gsnav:latest
          resources:
            requests: { cpu: "4", memory: 8Gi }
          env:
            - name: SHARDS
              value: "16"
          command: ["/bin/sh", "-c"]
          args:
            - >-
              mkdir -p /results/recordings &&
              gsnav eval --episodes /data/eval.json.gz
              --shard "$JOB_COMPLETION_INDEX/$SHARDS"
              --out "/results/shard_$JOB_COMPLETION_INDEX.jsonl"
              --record-dir /results/recordings --resume
          volumeMounts:
            - { name: data, mountPath: /data, readOnly: true }
            - { name: results, mountPath: /results }
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: gsnav-data }
        - name: results
          persistentVolumeClaim: { claimName: gsnav-results }
