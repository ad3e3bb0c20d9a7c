# "Predict + evaluate the WOMD validation split" as a Kubernetes Indexed Job: pod I runs shard
# I/N (redmotion reads JOB_COMPLETION_INDEX, and the count from REDMOTION_SHARD_COUNT, which
# must equal `completions`). A retried pod whose outputs exist does nothing; a pod killed
# mid-way left no partial file. Then run merge.yaml (or `kubectl wait` and apply it).
#
#   kubectl apply -f predict-evaluate.yaml
#   kubectl wait --for=condition=complete job/redmotion-val --timeout=4h
#   kubectl apply -f merge.yaml
#
# Assumes an image with the `redmotion` binary (deploy/Dockerfile) and a ReadWriteMany volume
# `womd` holding /data/womd/validation, the checkpoint under /data/runs, and /data/out.
apiVersion: batch/v1
kind: Job
metadata:
  name: redmotion-val
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: redmotion:latest
          env:
            - name: REDMOTION_SHARD_COUNT
              value: "16"
            - name: RAYON_NUM_THREADS
              value: "8"
          resources:
            requests: {cpu: "8", memory: 8Gi}
            limits: {memory: 8Gi}
          command: ["/bin/sh", "-ec"]
          args:
            - |
              suffix=$(printf '%05d-of-%05d' "$JOB_COMPLETION_INDEX" "$REDMOTION_SHARD_COUNT")
              redmotion predict --checkpoint /data/runs/redmotion-a --data /data/womd/validation \
                --out /data/out/preds.binproto --account me@example.org --affiliation "My Lab"
              redmotion evaluate --scenarios /data/womd/validation \
                --submission "/data/out/preds-$suffix.binproto" --state /data/out/metrics.state
          volumeMounts:
            - {name: womd, mountPath: /data}
      volumes:
        - name: womd
          persistentVolumeClaim: {claimName: womd}
