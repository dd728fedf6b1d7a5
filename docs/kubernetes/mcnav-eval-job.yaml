# mcnav eval as a Kubernetes Indexed Job: pod i runs shard i/4 (`--shard auto/4` reads JOB_COMPLETION_INDEX;
# Kubernetes does not export the count, so it is written into the arguments and must equal `completions`).
# Each shard writes /results/nightly-on/shards/<i>/ on a shared volume and resumes it when a pod is retried.
# When the Job has completed, merge the shards (docs/cluster.md):
#   kubectl wait --for=condition=complete --timeout=24h job/mcnav-eval-on && kubectl apply -f mcnav-merge-job.yaml
# Replace the image (any image holding the `mcnav` binary: it embeds its profiles, detector and priors) and the
# claims holding the scenes/episodes (read-only) and the results.
apiVersion: batch/v1
kind: Job
metadata:
  name: mcnav-eval-on
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: mcnav
          image: registry.example.org/mcnav:latest
          command: ["mcnav"]
          # The JSON-style list keeps the arguments on one line (tests/cluster.rs parses them with mcnav itself).
          args: ["eval", "--profile", "mcnav-on", "--episodes", "/data/episodes/on/val_mini", "--scenes", "/data/scenes", "--agent", "mcnav", "-j", "2", "--shard", "auto/4", "--quiet", "--out", "/results/nightly-on/shards/$(JOB_COMPLETION_INDEX)"]
          env:
            - name: MCNAV_CACHE
              value: /results/cache
            - name: XDG_RUNTIME_DIR
              value: /tmp
          resources:
            requests: {cpu: "2", memory: 4Gi}
            limits: {cpu: "2", memory: 8Gi}
          volumeMounts:
            - {name: data, mountPath: /data, readOnly: true}
            - {name: results, mountPath: /results}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: mcnav-data}
        - name: results
          persistentVolumeClaim: {claimName: mcnav-results}
