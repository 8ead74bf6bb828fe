# Merges the shards of deploy/kubernetes/campaign-job.yaml into /results/merged.
# Fails (exit 2) when a shard is missing, a case is in two shards, or the shards ran
# different campaigns; exit 1 means some cases failed their criteria (see report.md).
apiVersion: batch/v1
kind: Job
metadata:
  name: dct-campaign-merge
  labels:
    app: dct-bench
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example/dct-bench:campaign
          command: ["/bin/sh", "-c"]
          args:
            - dct-bench merge /results/merged /results/shard-*; rc=$?; [ $rc -le 1 ]
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: campaign-results
