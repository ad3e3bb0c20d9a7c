# The merge step after redmotion-val completed: the upload archive and the metrics of the whole
# split (bit-identical to one process). Fails, naming them, if any shard's outputs are missing.
apiVersion: batch/v1
kind: Job
metadata:
  name: redmotion-val-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: redmotion:latest
          command: ["/bin/sh", "-ec"]
          args:
            - |
              redmotion merge-submission /data/out/preds-*-of-00016.binproto \
                --out /data/out/submission.tar.gz
              redmotion merge-metrics /data/out/metrics-*-of-00016.state \
                --json /data/out/metrics.json | tee /data/out/metrics.txt
          volumeMounts:
            - {name: womd, mountPath: /data}
      volumes:
        - name: womd
          persistentVolumeClaim: {claimName: womd}
