# A campaign as a Kubernetes Indexed Job: one pod per shard, K = JOB_COMPLETION_INDEX.
# Every shard writes /results/shard-K on a shared volume; merge afterwards with
# campaign-merge.yaml (or `dct-bench merge` wherever the volume is mounted).
#   kubectl apply -f deploy/kubernetes/campaign-job.yaml
#   kubectl wait --for=condition=complete job/dct-campaign --timeout=2h
# SHARDS, completions and parallelism must be the same number.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: campaign-results
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 2Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: dct-campaign
  labels:
    app: dct-bench
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  # A pod that fails (node lost, OOM) is retried for its index only; --resume in the entry
  # point then computes only the cases that index had not finished.
  backoffLimitPerIndex: 2
  maxFailedIndexes: 0
  template:
    metadata:
      labels:
        app: dct-bench
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example/dct-bench:campaign
          env:
            - name: CAMPAIGN
              value: bench-configs/campaigns/paper_crossing_preselect.toml
            - name: SHARDS
              value: "4"
            - name: OUT
              value: /results
          resources:
            # One worker per core; a case without series needs about 10 MB.
            requests:
              cpu: "2"
              memory: 256Mi
            limits:
              memory: 1Gi
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: campaign-results
