# Merge the shards of mcnav-eval-job.yaml into /results/nightly-on once that Job has completed. `mcnav merge`
# refuses an incomplete set (naming the missing shards and episodes) unless given --partial.
apiVersion: batch/v1
kind: Job
metadata:
  name: mcnav-merge-on
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: mcnav
          image: registry.example.org/mcnav:latest
          command: ["mcnav"]
          args: ["merge", "/results/nightly-on/shards/0", "/results/nightly-on/shards/1", "/results/nightly-on/shards/2", "/results/nightly-on/shards/3", "--out", "/results/nightly-on"]
          volumeMounts:
            - {name: data, mountPath: /data, readOnly: true}
            - {name: results, mountPath: /results}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: mcnav-data}
        - name: results
          persistentVolumeClaim: {claimName: mcnav-results}
